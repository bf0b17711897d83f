//! Participants: pseudonymous codes, unique per study.

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{message, spawn_app};

#[tokio::test]
async fn participants_are_added_listed_edited_and_deleted() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let list = format!("/api/v1/studies/{id}/participants");
    let (status, p) = api.post(&list, json!({"code": "C01", "group": "child", "age_years": 9, "sex": "female", "notes": "glasses"})).await;
    assert_eq!(status, StatusCode::CREATED);
    assert_eq!(
        (
            p["code"].as_str(),
            p["group"].as_str(),
            p["age_years"].as_i64()
        ),
        (Some("C01"), Some("child"), Some(9))
    );
    api.post(&list, json!({"code": "A01", "group": "adult"}))
        .await;
    let all = api.get(&list).await.1;
    assert_eq!(all.as_array().unwrap().len(), 2);
    assert_eq!(
        all[0]["code"], "C01",
        "children are listed first, as in the paper"
    );
    assert_eq!(all[1]["sex"], "unknown", "sex defaults to unknown");

    let pid = p["id"].as_i64().unwrap();
    let (status, edited) = api
        .put(
            &format!("/api/v1/participants/{pid}"),
            json!({"code": "C02", "group": "child", "age_years": 10}),
        )
        .await;
    assert_eq!(
        (status, edited["code"].as_str()),
        (StatusCode::OK, Some("C02"))
    );
    assert_eq!(
        api.delete(&format!("/api/v1/participants/{pid}")).await,
        StatusCode::NO_CONTENT
    );
    assert_eq!(
        api.get(&format!("/api/v1/participants/{pid}")).await.0,
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn a_duplicate_code_is_a_conflict_that_says_so() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let list = format!("/api/v1/studies/{id}/participants");
    api.post(&list, json!({"code": "C01", "group": "child"}))
        .await;
    let (status, body) = api
        .post(&list, json!({"code": "C01", "group": "adult"}))
        .await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert_eq!(
        message(&body),
        "a participant with this code already exists in the study"
    );

    let browser = app.login("ada@lab.example").await;
    let page = browser
        .submit(
            &format!("/studies/{id}/participants"),
            &[("code", "C01"), ("group", "adult"), ("age_years", "30")],
        )
        .await;
    assert_eq!(page.status(), StatusCode::CONFLICT);
    let html = page.text().await.unwrap();
    assert!(
        html.contains("already exists") && html.contains(r#"value="30""#),
        "the form is shown again as typed"
    );
    assert_eq!(app.count("participants").await, 1);
}

#[tokio::test]
async fn wrong_fields_are_refused_with_what_is_wrong() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let list = format!("/api/v1/studies/{id}/participants");
    let cases = [
        (
            json!({"code": "C01", "group": "teen"}),
            "unknown variant `teen`",
        ),
        (
            json!({"code": "Anna Smith", "group": "child"}),
            "not a name",
        ),
        (
            json!({"code": "C01", "group": "child", "age_years": 200}),
            "between 0 and 120",
        ),
        (json!({"group": "child"}), "missing field `code`"),
    ];
    for (body, expected) in cases {
        let (status, answer) = api.post(&list, body.clone()).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert!(message(&answer).contains(expected), "{body} → {answer}");
    }
    let browser = app.login("ada@lab.example").await;
    let page = browser
        .submit(
            &format!("/studies/{id}/participants"),
            &[("code", "C01"), ("group", "child"), ("age_years", "nine")],
        )
        .await;
    assert_eq!(page.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        page.text()
            .await
            .unwrap()
            .contains("age years must be a whole number of years")
    );
    assert_eq!(app.count("participants").await, 0);
}

#[tokio::test]
async fn the_participant_form_adds_and_edits_through_the_pages() {
    let app = spawn_app().await;
    let (_, id) = app.experimenter_study().await;
    let browser = app.login("ada@lab.example").await;
    let new = browser
        .get(&format!("/studies/{id}/participants/new"))
        .await;
    assert_eq!(new.status(), StatusCode::OK);
    let added = browser
        .submit(
            &format!("/studies/{id}/participants"),
            &[
                ("code", "C07"),
                ("group", "child"),
                ("age_years", "8"),
                ("sex", "male"),
                ("notes", ""),
            ],
        )
        .await;
    assert_eq!(added.status(), StatusCode::SEE_OTHER);
    let page = browser
        .get(&format!("/studies/{id}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains("Participant C07 added.") && page.contains("<td>C07</td>"));
    let pid: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT id FROM participants"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    let form = browser
        .get(&format!("/participants/{pid}/edit"))
        .await
        .text()
        .await
        .unwrap();
    assert!(form.contains(r#"value="C07""#) && form.contains(r#"value="male" selected"#));
    let saved = browser
        .submit(
            &format!("/participants/{pid}/edit"),
            &[
                ("code", "C08"),
                ("group", "child"),
                ("age_years", ""),
                ("sex", "male"),
            ],
        )
        .await;
    assert_eq!(saved.status(), StatusCode::SEE_OTHER);
    let age: Option<i64> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT age_years FROM participants"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(age, None, "an emptied age is stored as unknown");
}

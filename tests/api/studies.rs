//! Studies through the API and the pages.

use gazelab::account::Role;
use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{fixture_video, message, spawn_app};

#[tokio::test]
async fn an_experimenter_creates_a_study_and_only_its_members_see_it() {
    let app = spawn_app().await;
    let ada = app.add_user("ada@lab.example", Role::Experimenter).await;
    let bob = app.add_user("bob@lab.example", Role::Experimenter).await;
    let root = app.add_user("root@lab.example", Role::Admin).await;
    let (ada, bob, root) = (
        app.api_as(&ada).await,
        app.api_as(&bob).await,
        app.api_as(&root).await,
    );

    let (status, study) = ada
        .post(
            "/api/v1/studies",
            json!({"name": "Social gaze", "description": "Nao"}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED);
    let id = study["id"].as_i64().unwrap();

    assert_eq!(
        ada.get("/api/v1/studies").await.1.as_array().unwrap().len(),
        1
    );
    assert_eq!(
        bob.get("/api/v1/studies").await.1.as_array().unwrap().len(),
        0
    );
    assert_eq!(
        bob.get(&format!("/api/v1/studies/{id}")).await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        root.get(&format!("/api/v1/studies/{id}")).await.0,
        StatusCode::OK,
        "admins see every study"
    );

    let (status, _) = ada
        .post(
            &format!("/api/v1/studies/{id}/members"),
            json!({"email": "bob@lab.example"}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED);
    assert_eq!(
        bob.get(&format!("/api/v1/studies/{id}")).await.1["name"],
        "Social gaze"
    );
}

#[tokio::test]
async fn a_study_without_a_name_is_refused_with_the_field_named() {
    let app = spawn_app().await;
    let ada = app.add_user("ada@lab.example", Role::Experimenter).await;
    let api = app.api_as(&ada).await;
    let (status, body) = api.post("/api/v1/studies", json!({"name": "   "})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["field"], "name");
    let (status, body) = api
        .post("/api/v1/studies", json!({"title": "wrong field"}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&body).contains("missing field `name`"), "{body}");

    let browser = app.login("ada@lab.example").await;
    let page = browser
        .submit("/studies", &[("name", ""), ("description", "kept")])
        .await;
    assert_eq!(page.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let html = page.text().await.unwrap();
    assert!(
        html.contains("name is required") && html.contains(">kept</textarea>"),
        "the form comes back with what was typed"
    );
    assert_eq!(app.count("studies").await, 0);
}

#[tokio::test]
async fn an_annotator_cannot_create_studies() {
    let app = spawn_app().await;
    let ann = app.add_user("ann@lab.example", Role::Annotator).await;
    let (status, body) = app
        .api_as(&ann)
        .await
        .post("/api/v1/studies", json!({"name": "x"}))
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    assert!(message(&body).contains("experimenters and admins"));
}

#[tokio::test]
async fn deleting_a_study_removes_its_participants_videos_and_files() {
    let app = spawn_app().await;
    let ada = app.add_user("ada@lab.example", Role::Experimenter).await;
    let api = app.api_as(&ada).await;
    let id = api
        .post("/api/v1/studies", json!({"name": "Doomed"}))
        .await
        .1["id"]
        .as_i64()
        .unwrap();
    let p = format!("/api/v1/studies/{id}/participants");
    assert_eq!(
        api.post(&p, json!({"code": "C01", "group": "child"}))
            .await
            .0,
        StatusCode::CREATED
    );
    assert_eq!(
        api.upload(id, fixture_video(), &[]).await.0,
        StatusCode::CREATED
    );
    assert_eq!(app.stored_files().len(), 1);

    let browser = app.login("ada@lab.example").await;
    let done = browser.submit(&format!("/studies/{id}/delete"), &[]).await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        api.get(&format!("/api/v1/studies/{id}")).await.0,
        StatusCode::NOT_FOUND
    );
    for table in [
        "studies",
        "participants",
        "videos",
        "study_members",
        "blobs",
    ] {
        assert_eq!(app.count(table).await, 0, "{table} keeps no orphan rows");
    }
    assert!(app.stored_files().is_empty(), "{:?}", app.stored_files());
    let gone = browser.get(&format!("/studies/{id}")).await;
    assert_eq!(gone.status(), StatusCode::NOT_FOUND);
    assert!(
        gone.text().await.unwrap().contains("study not found"),
        "a page, not JSON"
    );
}

#[tokio::test]
async fn a_study_is_renamed_through_its_edit_form() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    let browser = app.login("ada@lab.example").await;
    let created = browser.submit("/studies", &[("name", "Draft name")]).await;
    let location = created.headers()["location"].to_str().unwrap().to_owned();
    let saved = browser
        .submit(
            &format!("{location}/edit"),
            &[("name", "Final name"), ("description", "")],
        )
        .await;
    assert_eq!(saved.status(), StatusCode::SEE_OTHER);
    let page = browser.get(&location).await.text().await.unwrap();
    assert!(
        page.contains("<h1>Final name</h1>") && page.contains("Study saved."),
        "flash shown once"
    );
    let again = browser.get(&location).await.text().await.unwrap();
    assert!(
        !again.contains("Study saved."),
        "the flash message is gone on the next page"
    );
}

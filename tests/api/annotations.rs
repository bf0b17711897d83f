//! Several annotations per video: each annotator's own, the reference the labels use, copies,
//! assignments, and agreement between annotators, through the real server.

use gazelab::account::Role;
use reqwest::{Method, StatusCode};
use serde_json::{Value, json};

use crate::helpers::{Api, json as read, message, spawn_app};

async fn patch(api: &Api, path: &str, body: Value) -> (StatusCode, Value) {
    read(
        api.request(Method::PATCH, path)
            .json(&body)
            .send()
            .await
            .unwrap(),
    )
    .await
}

/// A box over the whole 1920 × 1080 picture for person 1 from frame 0.
fn whole_picture() -> Value {
    json!({"tracks": [{"slot": "person1.body", "keyframes": [{"frame": 0, "x": 0, "y": 0, "w": 1920, "h": 1080}]}]})
}

#[tokio::test]
async fn each_annotator_draws_their_own_and_the_labels_follow_the_reference_the_experimenter_picks()
{
    let app = spawn_app().await;
    let (api, study, participant, video) = crate::recordings::paper_setup(&app).await;
    let recording = crate::recordings::import_example(&api, participant, video, 4.0).await;
    let mut annotators = Vec::new();
    for email in ["ann@lab.example", "bea@lab.example", "cy@lab.example"] {
        annotators.push(app.member(&api, study, email, Role::Annotator).await.1);
    }
    let (ann, bea, cy) = (&annotators[0], &annotators[1], &annotators[2]);
    let scene = format!("/api/v1/videos/{video}/scene");

    // Ann's first save starts the video's reference, hers.
    let (status, saved) = ann
        .put(&scene, json!({"version": 0, "scene": whole_picture()}))
        .await;
    assert_eq!(status, StatusCode::OK, "{saved}");
    let first = saved["annotation_id"].as_i64().unwrap();

    // Bea reads the reference but may not change it.
    assert_eq!(bea.get(&scene).await.1["annotation_id"], first);
    let (status, body) = bea
        .put(&scene, json!({"version": 1, "scene": {"tracks": []}}))
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    assert!(
        message(&body).contains("annotators edit their own"),
        "{body}"
    );

    // She starts her own, empty, once.
    let annotations = format!("/api/v1/videos/{video}/annotations");
    let (status, own) = bea.post(&annotations, json!({})).await;
    assert_eq!(status, StatusCode::CREATED, "{own}");
    assert_eq!(own["is_reference"], false);
    assert_eq!(own["version"], 0);
    let second = own["id"].as_i64().unwrap();
    assert_eq!(
        bea.post(&annotations, json!({})).await.0,
        StatusCode::CONFLICT
    );
    let hers = format!("{scene}?annotation={second}");
    let (status, saved) = bea
        .put(&hers, json!({"version": 0, "scene": {"tracks": []}}))
        .await;
    assert_eq!(status, StatusCode::OK, "{saved}");
    assert_eq!(saved["annotation_id"], second);

    // Ann cannot open Bea's, for reading or editing; the page neither.
    assert_eq!(ann.get(&hers).await.0, StatusCode::NOT_FOUND);
    assert_eq!(
        ann.put(&hers, json!({"version": 2, "scene": whole_picture()}))
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    let ann_browser = app.login("ann@lab.example").await;
    assert_eq!(
        ann_browser
            .get(&format!("/videos/{video}/annotate?annotation={second}"))
            .await
            .status(),
        StatusCode::NOT_FOUND
    );
    let ids = |list: &Value| -> Vec<i64> {
        list.as_array()
            .unwrap()
            .iter()
            .map(|a| a["id"].as_i64().unwrap())
            .collect()
    };
    assert_eq!(ids(&ann.get(&annotations).await.1), [first]);
    assert_eq!(ids(&bea.get(&annotations).await.1), [first, second]);
    assert_eq!(ids(&api.get(&annotations).await.1), [first, second]);

    // Cy starts from a copy of the reference: its keyframes, kept as a "copy" version.
    let (status, copy) = cy.post(&annotations, json!({"from": first})).await;
    assert_eq!(status, StatusCode::CREATED, "{copy}");
    let third = copy["id"].as_i64().unwrap();
    assert_eq!(copy["copied_from"], first);
    let (_, copied) = cy.get(&format!("{scene}?annotation={third}")).await;
    assert_eq!(copied["scene"], ann.get(&scene).await.1["scene"]);
    let (_, history) = cy
        .get(&format!(
            "/api/v1/videos/{video}/scene/versions?annotation={third}"
        ))
        .await;
    assert_eq!(history[0]["kind"], "copy");
    // Cy cannot copy Bea's, which she cannot see.
    let (_, dan) = app
        .member(&api, study, "dan@lab.example", Role::Annotator)
        .await;
    assert_eq!(
        dan.post(&annotations, json!({"from": second})).await.0,
        StatusCode::NOT_FOUND
    );
    // Restoring a version of someone else's annotation is refused too.
    let (_, ann_history) = ann
        .get(&format!("/api/v1/videos/{video}/scene/versions"))
        .await;
    let anns_version = ann_history[0]["version"].as_i64().unwrap();
    assert_eq!(
        bea.post(
            &format!("/api/v1/videos/{video}/scene/versions/{anns_version}/restore"),
            json!({})
        )
        .await
        .0,
        StatusCode::FORBIDDEN
    );

    // The labels name the reference; the experimenter makes Bea's (empty) the reference
    // and every frame Ann's box labelled person 1 is labelled otherwise.
    let labels = format!("/api/v1/recordings/{recording}/labels");
    let (_, before) = api.get(&labels).await;
    assert_eq!(before["annotation_id"], first);
    let person1 = |l: &Value| {
        l["frames"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|f| f.as_str() == Some("person1"))
            .count()
    };
    let on_person1 = person1(&before);
    assert!(on_person1 > 0, "{before}");
    assert_eq!(
        ann.post(
            &format!("/api/v1/videos/{video}/annotations/{second}/reference"),
            json!({})
        )
        .await
        .0,
        StatusCode::FORBIDDEN,
        "the reference is the experimenters' choice"
    );
    let (status, chosen) = api
        .post(
            &format!("/api/v1/videos/{video}/annotations/{second}/reference"),
            json!({}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{chosen}");
    assert_eq!(chosen["is_reference"], true);
    let (_, after) = api.get(&labels).await;
    assert_eq!(after["annotation_id"], second);
    assert_eq!(person1(&after), 0);
    let (_, metrics) = api.get(&format!("/api/v1/studies/{study}/metrics")).await;
    assert_eq!(metrics["rows"][0]["annotation_id"], second);
    // Bea owns the reference now, and Ann cannot change it any more.
    assert_eq!(
        ann.put(&scene, json!({"version": 3, "scene": whole_picture()}))
            .await
            .0,
        StatusCode::FORBIDDEN
    );
    assert_eq!(bea.get(&scene).await.1["annotation_id"], second);
}

#[tokio::test]
async fn assignments_move_from_to_do_to_reviewed_and_each_side_sets_only_its_own_states() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let (ann, ann_api) = app
        .member(&api, study, "ann@lab.example", Role::Annotator)
        .await;
    let (_, bea_api) = app
        .member(&api, study, "bea@lab.example", Role::Annotator)
        .await;
    app.add_user("out@lab.example", Role::Annotator).await;
    let assign = format!("/api/v1/studies/{study}/assignments");
    let (status, body) = api
        .post(
            &assign,
            json!({"video_id": video, "email": "out@lab.example"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(message(&body).contains("not a member"), "{body}");
    let (status, a) = api
        .post(
            &assign,
            json!({"video_id": video, "email": "ann@lab.example", "note": "hands too"}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{a}");
    assert_eq!(
        (a["state"].as_str(), a["note"].as_str()),
        (Some("to_do"), Some("hands too"))
    );
    let long = "x".repeat(501);
    assert_eq!(
        api.post(
            &assign,
            json!({"video_id": video, "email": "bea@lab.example", "note": long})
        )
        .await
        .0,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(
        ann_api
            .post(
                &assign,
                json!({"video_id": video, "email": "ann@lab.example"})
            )
            .await
            .0,
        StatusCode::FORBIDDEN
    );

    // Her start page lists it; her first save marks it in progress.
    let (_, mine) = ann_api.get("/api/v1/me/assignments").await;
    assert_eq!(mine[0]["video_id"], video);
    assert_eq!(mine[0]["state"], "to_do");
    let home = app
        .login("ann@lab.example")
        .await
        .get("/")
        .await
        .text()
        .await
        .unwrap();
    assert!(
        home.contains("My videos") && home.contains("hands too"),
        "{home}"
    );
    ann_api
        .put(
            &format!("/api/v1/videos/{video}/scene"),
            json!({"version": 0, "scene": {"tracks": []}}),
        )
        .await;
    assert_eq!(
        ann_api.get("/api/v1/me/assignments").await.1[0]["state"],
        "in_progress"
    );

    let hers = format!("/api/v1/videos/{video}/assignments/{}", ann.id.0);
    let (status, body) = patch(&ann_api, &hers, json!({"state": "reviewed"})).await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{body}");
    assert_eq!(
        patch(&ann_api, &hers, json!({"note": "done it"})).await.0,
        StatusCode::FORBIDDEN
    );
    assert_eq!(
        patch(&bea_api, &hers, json!({"state": "done"})).await.0,
        StatusCode::NOT_FOUND,
        "another annotator's assignment"
    );
    assert_eq!(
        patch(&ann_api, &hers, json!({"state": "finished"})).await.0,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    let (status, done) = patch(&ann_api, &hers, json!({"state": "done"})).await;
    assert_eq!(
        (status, done["state"].as_str()),
        (StatusCode::OK, Some("done"))
    );
    let (status, reviewed) = patch(&api, &hers, json!({"state": "reviewed"})).await;
    assert_eq!(
        (status, reviewed["state"].as_str()),
        (StatusCode::OK, Some("reviewed"))
    );
    assert_eq!(
        patch(&ann_api, &hers, json!({"state": "done"})).await.0,
        StatusCode::FORBIDDEN,
        "a review is not undone by the one reviewed"
    );

    // The study's progress page shows it; taking it back keeps her annotation.
    let page = app
        .login("ada@lab.example")
        .await
        .get(&format!("/studies/{study}/assignments"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        page.contains("ann@lab.example") && page.contains("reviewed"),
        "{page}"
    );
    assert_eq!(api.delete(&hers).await, StatusCode::NO_CONTENT);
    assert!(
        ann_api
            .get("/api/v1/me/assignments")
            .await
            .1
            .as_array()
            .unwrap()
            .is_empty()
    );
    assert_eq!(app.count("annotations").await, 1);
}

#[tokio::test]
async fn the_demo_compares_its_two_annotators_by_their_boxes_states_and_the_labels_they_give() {
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let (_, videos) = api.get(&format!("/api/v1/studies/{study}/videos")).await;
    let video = videos[0]["id"].as_i64().unwrap();
    let (_, list) = api
        .get(&format!("/api/v1/videos/{video}/annotations"))
        .await;
    let list = list.as_array().unwrap();
    assert_eq!(list.len(), 2, "{list:?}");
    assert_eq!(list[0]["is_reference"], true);
    assert_eq!(list[1]["owner"], gazelab::demo::DEMO_ANNOTATOR);
    let (a, b) = (
        list[0]["id"].as_i64().unwrap(),
        list[1]["id"].as_i64().unwrap(),
    );
    let path = format!("/api/v1/videos/{video}/annotations/agreement?a={a}&b={b}");
    let (status, r) = api.get(&path).await;
    assert_eq!(status, StatusCode::OK, "{r}");
    assert_eq!(r["first"]["annotation_id"], a);
    assert_eq!(r["second"]["annotator"], gazelab::demo::DEMO_ANNOTATOR);
    assert_eq!(r["recordings"].as_array().unwrap().len(), 24);
    let l5 = r["differ_l5"].as_f64().unwrap();
    assert!(
        l5 > 0.0 && l5 < 0.2,
        "a few pixels and frames change few labels: {l5}"
    );
    let body = r["scene"]["slots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["slot"] == "person1.body")
        .unwrap();
    // The second annotator's boxes lie at most 6 px off each way (synth::annotator).
    assert!(
        body["centre_px_mean"].as_f64().unwrap() <= 6.0 * 2f64.sqrt(),
        "{body}"
    );
    assert!(body["iou_mean"].as_f64().unwrap() > 0.8, "{body}");
    let stretches = body["disagreements"].as_array().unwrap();
    assert!(!stretches.is_empty());
    assert!(stretches.iter().all(|s| s["kind"] == "only_first"
        || s["kind"] == "only_second"
        || s["kind"] == "low_overlap"));

    // The CSV holds the same figures, one per row.
    let csv = api.text(&format!("{path}&format=csv")).await;
    let row = csv
        .lines()
        .find(|l| l.starts_with("downstream,all,differ_l5,"))
        .unwrap();
    let value: f64 = row.rsplit(',').next().unwrap().parse().unwrap();
    assert!((value - l5).abs() < 1e-12, "{row} vs {l5}");

    // The page says it in words a paper can use.
    let browser = app
        .try_login(gazelab::demo::DEMO_EMAIL, gazelab::demo::DEMO_PASSWORD)
        .await
        .unwrap();
    let page = browser
        .get(&format!("/videos/{video}/agreement"))
        .await
        .text()
        .await
        .unwrap();
    let percent = format!("{:.1}\u{a0}%", l5 * 100.0);
    assert!(page.contains(&percent), "{percent} in the headline");
    assert!(page.contains("frame labels"));

    // A third annotator's copy of the second's brings Fleiss and Krippendorff.
    let (_, cy) = app
        .member(&api, study.0, "cy@lab.example", Role::Annotator)
        .await;
    assert_eq!(
        cy.post(
            &format!("/api/v1/videos/{video}/annotations"),
            json!({"from": b})
        )
        .await
        .0,
        StatusCode::NOT_FOUND,
        "an annotator cannot copy another annotator's"
    );
    let (status, third) = cy
        .post(
            &format!("/api/v1/videos/{video}/annotations"),
            json!({"from": a}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{third}");
    let c = third["id"].as_i64().unwrap();
    let (status, many) = api
        .get(&format!(
            "/api/v1/videos/{video}/annotations/agreement/many?ids={a},{b},{c}"
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{many}");
    assert_eq!(many["annotations"], 3);
    let page = browser
        .get(&format!("/videos/{video}/agreement"))
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains("All 3 annotations at once"));
}

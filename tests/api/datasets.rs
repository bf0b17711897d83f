//! Training datasets on the demo's synthetic study: the paper's eight in one call, counts
//! per class and participant, and exports a Keras user can load.

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::spawn_app;

#[tokio::test]
async fn the_papers_eight_datasets_count_and_export_their_windows() {
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let (status, made) = api
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper?set=L5"),
            json!({}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{made}");
    let made = made.as_array().unwrap().clone();
    assert_eq!(made.len(), 8);
    // Again: the same eight, nothing doubled.
    let again = api
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper?set=L5"),
            json!({}),
        )
        .await
        .1;
    assert_eq!(again.as_array().unwrap().len(), 8);
    assert_eq!(
        api.get(&format!("/api/v1/studies/{study}/datasets"))
            .await
            .1
            .as_array()
            .unwrap()
            .len(),
        8
    );

    let id = |i: usize| made[i]["id"].as_i64().unwrap();
    let summary = |d: i64| {
        let api = &api;
        async move {
            api.get(&format!("/api/v1/studies/{study}/datasets/{d}"))
                .await
                .1
        }
    };
    let children_animation = summary(id(0)).await;
    assert_eq!(made[0]["name"], "children, animation (L5)");
    let per_participant = children_animation["per_participant"].as_array().unwrap();
    assert_eq!(per_participant.len(), 12);
    assert!(
        per_participant
            .iter()
            .all(|p| p[0].as_str().unwrap().starts_with('C'))
    );
    let n = children_animation["samples"].as_u64().unwrap();
    let by_class: u64 = children_animation["per_class"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c[1].as_u64().unwrap())
        .sum();
    assert_eq!(by_class, n);
    // At most one window per frame but the last 30, per participant; blinks and `none`
    // frames take some away.
    assert!(n > 12 * 2000 && n < 12 * 3570, "{n} windows");
    // Both groups on the animation hold exactly the children's and the adults' windows.
    let adults_animation = summary(id(2)).await["samples"].as_u64().unwrap();
    assert_eq!(
        summary(id(4)).await["samples"].as_u64().unwrap(),
        n + adults_animation
    );

    let (status, small) = api
        .post(
            &format!("/api/v1/studies/{study}/datasets"),
            json!({"name": "C01 every 10th", "spec": {"participants": ["C01"], "step": 10, "set": "L13"}}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{small}");
    let windows = small["samples"].as_u64().unwrap() as usize;
    assert!(windows > 300 && windows <= 2 * 357, "{windows}");
    let d = small["id"].as_i64().unwrap();
    let bytes = |file: &str| {
        let api = &api;
        let path = format!("/api/v1/studies/{study}/datasets/{d}/export?file={file}");
        async move {
            api.request(reqwest::Method::GET, &path)
                .send()
                .await
                .unwrap()
                .bytes()
                .await
                .unwrap()
        }
    };
    let x = bytes("x").await;
    assert_eq!(&x[..6], b"\x93NUMPY");
    let header = String::from_utf8_lossy(&x[10..128]);
    assert!(
        header.contains(&format!("'shape': ({windows}, 30, 28)")),
        "{header}"
    );
    assert_eq!(
        x.len() - 128,
        windows * 30 * 28 * 4,
        "float32 values after a 128-byte header"
    );
    let y = bytes("y").await;
    assert!(String::from_utf8_lossy(&y[10..80]).contains(&format!("({windows},)")));
    let groups = bytes("groups").await;
    assert!(String::from_utf8_lossy(&groups[10..80]).contains("'<U3'"));
    let csv = String::from_utf8(bytes("csv").await.to_vec()).unwrap();
    assert_eq!(csv.lines().count(), windows * 30 + 1);
    assert!(csv.starts_with("window,participant,video_id,frame,step,target,p1.present"));

    let (status, body) = api
        .post(
            &format!("/api/v1/studies/{study}/datasets"),
            json!({"name": "C01 every 10th", "spec": {}}),
        )
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    let (status, _) = api
        .post(
            &format!("/api/v1/studies/{study}/datasets"),
            json!({"name": "x", "spec": {"step": 0}}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, _) = api
        .post(
            &format!("/api/v1/studies/{study}/datasets"),
            json!({"name": "x", "spec": {"colour": "red"}}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        api.get(&format!(
            "/api/v1/studies/{study}/datasets/{d}/export?file=zip"
        ))
        .await
        .0,
        StatusCode::BAD_REQUEST
    );
}

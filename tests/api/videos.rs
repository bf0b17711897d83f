//! Video upload, metadata, playback with Range, and what an interrupted or oversized
//! upload leaves behind (nothing).

use gazelab::account::Role;
use reqwest::StatusCode;
use serde_json::json;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::helpers::{fixture_video, message, spawn_app, spawn_app_with};

#[tokio::test]
async fn an_upload_reads_geometry_and_timing_from_the_container() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let (status, video) = api
        .upload(id, fixture_video(), &[("kind", "animation")])
        .await;
    assert_eq!(status, StatusCode::CREATED, "{video}");
    assert_eq!(
        video["title"], "clip",
        "the title defaults to the file name"
    );
    assert_eq!(video["kind"], "animation");
    assert_eq!(
        (video["width"].as_i64(), video["height"].as_i64()),
        (Some(320), Some(180))
    );
    assert_eq!(
        (video["fps"].as_f64(), video["frame_count"].as_i64()),
        (Some(30.0), Some(60))
    );
    assert_eq!(video["duration_s"].as_f64(), Some(2.0));

    let sha = video["sha256"].as_str().unwrap();
    let files = app.stored_files();
    assert_eq!(files.len(), 1);
    assert!(
        files[0].ends_with(&format!("blobs/{}/{sha}", &sha[..2])),
        "stored under its hash: {files:?}"
    );
}

#[tokio::test]
async fn the_video_file_is_served_with_range_support_for_seeking() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let bytes = fixture_video();
    let vid = api.upload(id, bytes.clone(), &[]).await.1["id"]
        .as_i64()
        .unwrap();
    let path = format!("/api/v1/videos/{vid}/file");
    let whole = api
        .request(reqwest::Method::GET, &path)
        .send()
        .await
        .unwrap();
    assert_eq!(whole.headers()["content-type"], "video/mp4");
    assert_eq!(whole.headers()["accept-ranges"], "bytes");
    assert_eq!(whole.bytes().await.unwrap().as_ref(), bytes.as_slice());
    let part = api
        .request(reqwest::Method::GET, &path)
        .header("range", "bytes=100-199")
        .send()
        .await
        .unwrap();
    assert_eq!(part.status(), StatusCode::PARTIAL_CONTENT);
    assert_eq!(
        part.headers()["content-range"],
        format!("bytes 100-199/{}", bytes.len()).as_str()
    );
    assert_eq!(part.bytes().await.unwrap().as_ref(), &bytes[100..200]);
}

#[tokio::test]
async fn an_upload_over_the_limit_is_refused_and_leaves_nothing() {
    let app = spawn_app_with(|c| c.max_upload_bytes = 4_000).await;
    let (api, id) = app.experimenter_study().await;
    let (status, body) = api.upload(id, fixture_video(), &[]).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
    assert!(message(&body).contains("upload limit of 3.9 KiB"), "{body}");
    assert_eq!(
        (app.count("videos").await, app.count("blobs").await),
        (0, 0)
    );
    assert!(app.stored_files().is_empty(), "{:?}", app.stored_files());
}

#[tokio::test]
async fn an_upload_cut_off_midway_leaves_no_row_and_no_file() {
    let app = spawn_app().await;
    let (_, id) = app.experimenter_study().await;
    let token = gazelab::store::tokens::create(&app.store.db, gazelab::ids::UserId(1), "t")
        .await
        .unwrap()
        .1;
    let video = fixture_video();
    let boundary = "XyZ";
    let head = format!(
        "--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"a.mp4\"\r\nContent-Type: video/mp4\r\n\r\n"
    );
    let full_len = head.len() + video.len() + format!("\r\n--{boundary}--\r\n").len();
    let addr = app.base.trim_start_matches("http://");
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    let request = format!(
        "POST /api/v1/studies/{id}/videos HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: {full_len}\r\n\r\n{head}"
    );
    stream.write_all(request.as_bytes()).await.unwrap();
    stream.write_all(&video[..video.len() / 2]).await.unwrap();
    stream.shutdown().await.unwrap();
    let mut answer = Vec::new();
    let _ = stream.read_to_end(&mut answer).await;
    let answer = String::from_utf8_lossy(&answer);
    assert!(
        answer.is_empty() || answer.starts_with("HTTP/1.1 400"),
        "{answer}"
    );
    // The server has finished with the request once it answered or closed the connection.
    assert_eq!(
        (app.count("videos").await, app.count("blobs").await),
        (0, 0)
    );
    assert!(app.stored_files().is_empty(), "{:?}", app.stored_files());
}

#[tokio::test]
async fn a_file_that_is_not_a_video_is_refused_with_a_reason() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let (status, body) = api
        .upload(id, b"just some text pretending".to_vec(), &[])
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&body).contains("not an MP4 or WebM video"),
        "{body}"
    );
    let (status, body) = api
        .upload(id, fixture_video(), &[("kind", "cartoon")])
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&body).contains("kind must be one of"), "{body}");
    assert!(app.stored_files().is_empty());
    assert_eq!(app.count("videos").await, 0);
}

#[tokio::test]
async fn metadata_read_from_the_file_can_be_corrected() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let vid = api.upload(id, fixture_video(), &[]).await.1["id"]
        .as_i64()
        .unwrap();
    let path = format!("/api/v1/videos/{vid}");
    let fixed = json!({"title": "Animation", "kind": "animation", "width": 320, "height": 180, "fps": 29.97, "frame_count": 60});
    let (status, video) = api.put(&path, fixed).await;
    assert_eq!(
        (status, video["fps"].as_f64()),
        (StatusCode::OK, Some(29.97))
    );
    let bad = json!({"title": "Animation", "kind": "animation", "width": 320, "height": 180, "fps": 0, "frame_count": 60});
    let (status, body) = api.put(&path, bad).await;
    assert_eq!(
        (status, body["error"]["field"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("fps"))
    );
    assert_eq!(
        api.get(&path).await.1["fps"].as_f64(),
        Some(29.97),
        "a refused edit changes nothing"
    );
}

#[tokio::test]
async fn identical_uploads_share_one_file_until_the_last_is_deleted() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let a = api.upload(id, fixture_video(), &[("title", "A")]).await.1["id"]
        .as_i64()
        .unwrap();
    let b = api.upload(id, fixture_video(), &[("title", "B")]).await.1["id"]
        .as_i64()
        .unwrap();
    assert_eq!(app.stored_files().len(), 1);
    assert_eq!(
        api.delete(&format!("/api/v1/videos/{a}")).await,
        StatusCode::NO_CONTENT
    );
    assert_eq!(app.stored_files().len(), 1, "B still plays");
    assert_eq!(
        api.request(reqwest::Method::GET, &format!("/api/v1/videos/{b}/file"))
            .send()
            .await
            .unwrap()
            .status(),
        StatusCode::OK
    );
    assert_eq!(
        api.delete(&format!("/api/v1/videos/{b}")).await,
        StatusCode::NO_CONTENT
    );
    assert!(app.stored_files().is_empty());
}

#[tokio::test]
async fn an_annotator_member_watches_videos_but_cannot_change_them_or_see_participants() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let vid = api.upload(id, fixture_video(), &[]).await.1["id"]
        .as_i64()
        .unwrap();
    let ann = app.add_user("ann@lab.example", Role::Annotator).await;
    api.post(
        &format!("/api/v1/studies/{id}/members"),
        json!({"email": "ann@lab.example"}),
    )
    .await;
    let ann = app.api_as(&ann).await;
    assert_eq!(
        ann.get(&format!("/api/v1/studies/{id}/videos")).await.0,
        StatusCode::OK
    );
    let file = ann
        .request(reqwest::Method::GET, &format!("/api/v1/videos/{vid}/file"))
        .send()
        .await
        .unwrap();
    assert_eq!(file.status(), StatusCode::OK);
    assert_eq!(
        ann.upload(id, fixture_video(), &[]).await.0,
        StatusCode::FORBIDDEN
    );
    assert_eq!(
        ann.delete(&format!("/api/v1/videos/{vid}")).await,
        StatusCode::FORBIDDEN
    );
    assert_eq!(
        ann.get(&format!("/api/v1/studies/{id}/participants"))
            .await
            .0,
        StatusCode::FORBIDDEN
    );
}

#[tokio::test]
async fn the_upload_form_without_javascript_lands_on_the_video_page() {
    let app = spawn_app().await;
    let (_, id) = app.experimenter_study().await;
    let browser = app.login("ada@lab.example").await;
    let part = reqwest::multipart::Part::bytes(fixture_video())
        .file_name("animation.mp4")
        .mime_str("video/mp4")
        .unwrap();
    let form = reqwest::multipart::Form::new()
        .text("_csrf", browser.csrf.clone())
        .text("kind", "animation")
        .part("file", part);
    let response = browser
        .client
        .post(app.url(&format!("/studies/{id}/videos")))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::SEE_OTHER);
    let location = response.headers()["location"].to_str().unwrap().to_owned();
    let page = browser.get(&location).await.text().await.unwrap();
    assert!(
        page.contains("<h1>animation</h1>")
            && page.contains("320 × 180 px")
            && page.contains("60 (2.00 s)")
    );
}

#[tokio::test]
async fn a_webm_upload_is_recognised_by_its_content_and_served_as_webm() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let webm = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/tiny.webm")).unwrap();
    let (status, video) = api.upload(id, webm, &[("title", "VP9 clip")]).await;
    assert_eq!(status, StatusCode::CREATED, "{video}");
    assert_eq!(
        (
            video["content_type"].as_str(),
            video["frame_count"].as_i64()
        ),
        (Some("video/webm"), Some(60))
    );
    let vid = video["id"].as_i64().unwrap();
    let file = api
        .request(reqwest::Method::GET, &format!("/api/v1/videos/{vid}/file"))
        .send()
        .await
        .unwrap();
    assert_eq!(file.headers()["content-type"], "video/webm");
}

#[tokio::test]
async fn a_video_a_questionnaire_shows_cannot_be_deleted_and_says_why() {
    let app = spawn_app().await;
    let (api, id) = app.experimenter_study().await;
    let vid = api.upload(id, fixture_video(), &[]).await.1["id"]
        .as_i64()
        .unwrap();
    let draft = json!({"title": "Q", "statements": [], "conditions": [
        {"name": "a", "label": "", "video_id": vid}, {"name": "b", "label": "", "video_id": vid}]});
    assert_eq!(
        api.post(&format!("/api/v1/studies/{id}/questionnaires"), draft)
            .await
            .0,
        StatusCode::CREATED
    );
    let response = api
        .request(reqwest::Method::DELETE, &format!("/api/v1/videos/{vid}"))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::CONFLICT);
    let body: serde_json::Value = response.json().await.unwrap();
    assert!(message(&body).contains("still in use"), "{body}");
    assert_eq!(
        api.get(&format!("/api/v1/videos/{vid}")).await.0,
        StatusCode::OK
    );
    assert_eq!(app.stored_files().len(), 1, "its file stays");
}

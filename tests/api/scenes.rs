//! Scene documents through the API: versioned saves, validation, dense views.

use gazelab::account::Role;
use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{message, spawn_app};

#[tokio::test]
async fn an_annotator_keys_a_box_at_frames_0_and_30_and_finds_it_halfway_at_15() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let ann = app.add_user("ann@lab.example", Role::Annotator).await;
    api.post(
        &format!("/api/v1/studies/{study}/members"),
        json!({"email": "ann@lab.example"}),
    )
    .await;
    let ann = app.api_as(&ann).await;
    let path = format!("/api/v1/videos/{video}/scene");
    assert_eq!(ann.get(&path).await.1["version"], 0);

    let scene = json!({"tracks": [{"slot": "person1.body", "keyframes": [
        {"frame": 0, "x": 10, "y": 20, "w": 40, "h": 100}, {"frame": 30, "x": 70, "y": 20, "w": 40, "h": 100}]}],
        "states": [{"person": 1, "keyframes": [{"frame": 0, "distance_m": 2.0, "waving": true, "angle_deg": -60, "movement": 1}]}]});
    let (status, saved) = ann.put(&path, json!({"version": 0, "scene": scene})).await;
    assert_eq!(
        (status, saved["version"].as_i64()),
        (StatusCode::OK, Some(1)),
        "{saved}"
    );

    let (_, regions) = ann.get(&format!("/api/v1/videos/{video}/regions")).await;
    assert_eq!(
        regions["frames"][15][0],
        json!({"x": 40.0, "y": 20.0, "w": 40.0, "h": 100.0}),
        "halfway between the keyframes"
    );
    assert_eq!(
        regions["frames"][59][0]["x"], 70.0,
        "held after the last keyframe"
    );
    assert!(regions["frames"][15][1].is_null(), "no right hand track");

    let (_, features) = ann.get(&format!("/api/v1/videos/{video}/features")).await;
    assert_eq!(features["names"][5], "p1.angle_deg");
    assert_eq!(
        features["frames"][15].as_array().unwrap()[..7],
        [
            json!(1.0),
            json!(2.0),
            json!(1.0),
            json!(0.0),
            json!(0.0),
            json!(-60.0),
            json!(1.0)
        ]
    );

    let (status, body) = ann
        .put(&path, json!({"version": 0, "scene": {"tracks": []}}))
        .await;
    assert_eq!(
        status,
        StatusCode::CONFLICT,
        "a stale version does not overwrite"
    );
    assert!(message(&body).contains("changed by someone else"));
    assert_eq!(
        ann.get(&path).await.1["scene"]["tracks"]
            .as_array()
            .unwrap()
            .len(),
        1
    );

    let outside = json!({"tracks": [{"slot": "box", "keyframes": [{"frame": 0, "x": 300, "y": 0, "w": 40, "h": 40}]}]});
    let (status, body) = ann
        .put(&path, json!({"version": 1, "scene": outside}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&body).contains(
            "tracks[0].keyframes[0] (frame 0): the box must lie inside the 320×180 frame"
        ),
        "{body}"
    );
}

#[tokio::test]
async fn dense_views_download_as_csv_and_npy() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let scene = json!({"tracks": [{"slot": "box", "keyframes": [{"frame": 10, "x": 1, "y": 2, "w": 3, "h": 4}]}]});
    api.put(
        &format!("/api/v1/videos/{video}/scene"),
        json!({"version": 0, "scene": scene}),
    )
    .await;
    let get = |path: String| api.request(reqwest::Method::GET, &path).send();
    let csv = get(format!("/api/v1/videos/{video}/regions?format=csv"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(csv.lines().count(), 1 + 50, "frames 10 to 59 have the box");
    assert!(csv.contains("\n10,box,1,2,3,4\n"));
    let npy = get(format!("/api/v1/videos/{video}/features?format=npy"))
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert_eq!(&npy[..6], b"\x93NUMPY");
    let header = String::from_utf8_lossy(&npy[10..80]);
    assert!(
        header.contains("'shape': (60, 28)") && header.contains("'descr': '<f4'"),
        "{header}"
    );
    let npy = get(format!("/api/v1/videos/{video}/regions?format=npy"))
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert!(String::from_utf8_lossy(&npy[10..80]).contains("'shape': (60, 13, 4)"));
    let bad = get(format!("/api/v1/videos/{video}/features?format=xlsx"))
        .await
        .unwrap();
    assert_eq!(bad.status(), StatusCode::BAD_REQUEST);
}

#[tokio::test]
async fn autosave_edits_are_small_and_refused_when_stale() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let path = format!("/api/v1/videos/{video}/scene");
    let patch = |body: serde_json::Value| {
        api.request(reqwest::Method::PATCH, &path)
            .json(&body)
            .send()
    };
    let add = json!({"version": 0, "edits": [
        {"op": "set_keyframe", "slot": "person3.right_hand", "keyframe": {"frame": 5, "x": 1, "y": 1, "w": 10, "h": 10}},
        {"op": "set_state", "person": 3, "keyframe": {"frame": 5, "present": true, "pointing": true, "angle_deg": 30}}]});
    let (status, body) = crate::helpers::json(patch(add.clone()).await.unwrap()).await;
    assert_eq!(
        (status, body["version"].as_i64()),
        (StatusCode::OK, Some(1)),
        "{body}"
    );
    let (status, _) = crate::helpers::json(patch(add).await.unwrap()).await;
    assert_eq!(status, StatusCode::CONFLICT, "version 0 is stale now");
    let bad = json!({"version": 1, "edits": [{"op": "delete_keyframe", "slot": "person3.right_hand", "frame": 6}]});
    let (status, body) = crate::helpers::json(patch(bad).await.unwrap()).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&body).contains("no keyframe at frame 6"));
    let outside = json!({"version": 1, "edits": [{"op": "set_keyframe", "slot": "person3.right_hand", "keyframe": {"frame": 60, "outside": true}}]});
    let (status, body) = crate::helpers::json(patch(outside).await.unwrap()).await;
    assert_eq!(
        status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "frame 60 is past the 60-frame video: {body}"
    );
    let (_, features) = api.get(&format!("/api/v1/videos/{video}/features")).await;
    assert_eq!(
        features["frames"][10][17], 1.0,
        "person 3 points (their 4th feature)"
    );
}

#[tokio::test]
async fn cvat_xml_round_trips_and_a_cvat_for_images_file_is_refused_with_advice() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let scene = json!({"tracks": [{"slot": "person1.body", "keyframes": [
        {"frame": 0, "x": 10, "y": 20, "w": 40, "h": 100}, {"frame": 30, "x": 70, "y": 20, "w": 40, "h": 100}, {"frame": 45, "outside": true}]}],
        "states": [{"person": 1, "keyframes": [
            {"frame": 0, "distance_m": 3.0, "angle_deg": -60.0, "speaking": true},
            {"frame": 30, "distance_m": 1.5, "angle_deg": -60.0, "waving": true, "movement": 2}]}]});
    api.put(
        &format!("/api/v1/videos/{video}/scene"),
        json!({"version": 0, "scene": scene}),
    )
    .await;
    let xml = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/videos/{video}/scene/cvat"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(xml.contains("<version>1.1</version>") && xml.contains(r#"label="person1.body""#));

    let import = |version: i64, body: String| {
        api.request(
            reqwest::Method::POST,
            &format!("/api/v1/videos/{video}/scene/cvat?version={version}"),
        )
        .header("content-type", "application/xml")
        .body(body)
        .send()
    };
    let (status, body) = crate::helpers::json(import(1, xml).await.unwrap()).await;
    assert_eq!(
        (
            status,
            body["version"].as_i64(),
            body["report"]["imported_tracks"].as_i64()
        ),
        (StatusCode::OK, Some(2), Some(1)),
        "{body}"
    );
    let (_, saved) = api.get(&format!("/api/v1/videos/{video}/scene")).await;
    let tracks = |v: &serde_json::Value| {
        serde_json::from_value::<Vec<gazelab::scene::Track>>(v.clone()).unwrap()
    };
    assert_eq!(
        tracks(&saved["scene"]["tracks"]),
        tracks(&scene["tracks"]),
        "the same keyframes come back"
    );
    let states = |v: &serde_json::Value| {
        serde_json::from_value::<Vec<gazelab::scene::PersonStates>>(v.clone()).unwrap()
    };
    assert_eq!(
        states(&saved["scene"]["states"]),
        states(&scene["states"]),
        "states travel as attributes of the body's boxes"
    );

    let images = crate::fixtures::cvat_for_images();
    let (status, body) = crate::helpers::json(import(2, images).await.unwrap()).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&body).contains("CVAT for video 1.1"), "{body}");
}

/// Step 2 of the CVAT import form: the chosen file read, its tracks listed for mapping.
pub(crate) async fn cvat_mapping_page(
    browser: &crate::helpers::Browser,
    video: i64,
    xml: String,
) -> String {
    let form = reqwest::multipart::Form::new()
        .text("_csrf", browser.csrf.clone())
        .part(
            "file",
            reqwest::multipart::Part::text(xml).file_name("annotations.xml"),
        );
    let page = browser
        .client
        .post(browser.url(&format!("/videos/{video}/cvat")))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    page.text().await.unwrap()
}

/// Previews whose import never comes do not pile up: an account keeps two uploads waiting
/// (the third preview drops the oldest, which then asks to be chosen again), and the
/// others' waiting uploads are their own.
#[tokio::test]
async fn an_account_keeps_at_most_two_cvat_uploads_waiting() {
    let app = spawn_app().await;
    let (api, study, _participant, video) = crate::recordings::paper_setup(&app).await;
    let browser = app.login("ada@lab.example").await;
    let xml = String::from_utf8(crate::fixtures::fixture(
        "cvat/generated/head_tracks_elementtree.xml",
    ))
    .unwrap();
    let kept = || {
        app.stored_files()
            .into_iter()
            .filter(|f| f.rsplit('/').next().is_some_and(|n| n.starts_with("kept-")))
            .count()
    };
    let mut uploads = Vec::new();
    for _ in 0..3 {
        let page = cvat_mapping_page(&browser, video, xml.clone()).await;
        uploads.push(crate::helpers::between(&page, r#"name="upload" value=""#, "\"").to_owned());
    }
    assert_eq!(kept(), 2, "{:?}", app.stored_files());
    let oldest = browser
        .submit(
            &format!("/videos/{video}/cvat/import"),
            &[("version", "0"), ("upload", &uploads[0])],
        )
        .await;
    assert_eq!(oldest.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(oldest.text().await.unwrap().contains("choose it again"));
    // Another member of the study, given this account's name for a kept upload, reaches
    // nothing of it.
    app.member(
        &api,
        study,
        "grace@lab.example",
        gazelab::account::Role::Experimenter,
    )
    .await;
    let other = app.login("grace@lab.example").await;
    let foreign = other
        .submit(
            &format!("/videos/{video}/cvat/import"),
            &[("version", "0"), ("upload", &uploads[2])],
        )
        .await;
    assert_ne!(foreign.status(), StatusCode::SEE_OTHER);
    assert!(foreign.text().await.unwrap().contains("choose it again"));
    assert_eq!(kept(), 2);
}

/// The CVAT import form: a file's tracks are listed with slots guessed from their labels
/// (none for "head"), and the import takes the slots the annotator chose.
#[tokio::test]
async fn the_cvat_form_maps_free_labels_to_slots() {
    let app = spawn_app().await;
    let (api, _study, _participant, video) = crate::recordings::paper_setup(&app).await;
    let browser = app.login("ada@lab.example").await;
    let xml = String::from_utf8(crate::fixtures::fixture(
        "cvat/generated/head_tracks_elementtree.xml",
    ))
    .unwrap();
    let page = cvat_mapping_page(&browser, video, xml.clone()).await;
    let tracks = gazelab::scene::cvat::parse(&xml).unwrap();
    for t in &tracks {
        assert!(
            page.contains(&format!("name=\"map.{}\"", t.id)),
            "a row for track {}",
            t.id
        );
    }
    assert!(
        page.contains(r#"<option value="skip" selected>"#),
        "'head' has no slot to guess"
    );

    // The file read in step 2 is kept on the server; step 3 names it, not its text.
    let upload = crate::helpers::between(&page, r#"name="upload" value=""#, "\"").to_owned();
    assert!(
        !page.contains("<textarea"),
        "the XML does not travel through the page"
    );
    let version = "0".to_owned();
    let (a, b) = (
        format!("map.{}", tracks[0].id),
        format!("map.{}", tracks[1].id),
    );
    let done = browser
        .submit(
            &format!("/videos/{video}/cvat/import"),
            &[
                ("version", &version),
                ("upload", &upload),
                (&a, "person1.body"),
                (&b, "skip"),
            ],
        )
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        done.headers()["location"],
        format!("/videos/{video}/annotate").as_str()
    );
    let slots = crate::helpers::scene_slots(&api, video).await;
    assert_eq!(slots, ["person1.body"]);

    // Imported, the kept file is gone: the same step 3 again is told to choose it again.
    let again = browser
        .submit(
            &format!("/videos/{video}/cvat/import"),
            &[("version", "1"), ("upload", &upload)],
        )
        .await;
    assert_eq!(again.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(again.text().await.unwrap().contains("choose it again"));
    let forged = browser
        .submit(
            &format!("/videos/{video}/cvat/import"),
            &[("version", "1"), ("upload", "../gazelab.db")],
        )
        .await;
    assert_eq!(forged.status(), StatusCode::UNPROCESSABLE_ENTITY);
}

/// A long video annotated densely in CVAT: 200 tracks × 1,400 frames, every box with an
/// attribute, about 40 MB of XML. It imports through the API and through the form; past
/// the configured limit the answer is a 413 that names the limit and the setting.
#[tokio::test]
async fn a_40_mb_cvat_export_imports_through_the_api_and_the_form() {
    let xml = crate::fixtures::cvat_dense(200, 1400);
    assert!(xml.len() > 40_000_000, "{} bytes", xml.len());
    let app = spawn_app().await;
    let (api, _study, _participant, video) = crate::recordings::paper_setup(&app).await;
    let response = api
        .request(
            reqwest::Method::POST,
            &format!(
                "/api/v1/videos/{video}/scene/cvat?version=0&mapping=%7B%224%22%3A%22box%22%7D"
            ),
        )
        .header("content-type", "application/xml")
        .body(xml.clone())
        .send()
        .await
        .unwrap();
    let (status, body) = crate::helpers::json(response).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(
        body["report"]["imported_tracks"], 5,
        "four bodies by their labels, track 4 as the box by the mapping: {body}"
    );
    let (_, saved) = api.get(&format!("/api/v1/videos/{video}/scene")).await;
    let tracks = saved["scene"]["tracks"].as_array().unwrap();
    assert_eq!(tracks.len(), 5);
    assert_eq!(
        tracks[0]["keyframes"].as_array().unwrap().len(),
        140,
        "every tenth of the 1,400 frames is a keyframe"
    );

    let browser = app.login("ada@lab.example").await;
    let page = cvat_mapping_page(&browser, video, xml).await;
    assert!(
        page.contains(r#"name="map.199""#),
        "all 200 tracks are listed"
    );
    let upload = crate::helpers::between(&page, r#"name="upload" value=""#, "\"").to_owned();
    let done = browser
        .submit(
            &format!("/videos/{video}/cvat/import"),
            &[("version", "1"), ("upload", &upload), ("map.0", "skip")],
        )
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    let (_, saved) = api.get(&format!("/api/v1/videos/{video}/scene")).await;
    assert_eq!(saved["version"], 2);
    assert_eq!(saved["scene"]["tracks"].as_array().unwrap().len(), 3);
    assert!(
        app.stored_files().iter().all(|f| !f.contains("/data/tmp/")),
        "nothing of the uploads is left in tmp/: {:?}",
        app.stored_files()
    );
}

#[tokio::test]
async fn a_cvat_export_over_the_upload_limit_is_refused_with_the_limit_and_its_setting() {
    let app = crate::helpers::spawn_app_with(|c| c.max_upload_bytes = 1 << 20).await;
    let (api, _study, _participant, video) = crate::recordings::paper_setup(&app).await;
    let xml = crate::fixtures::cvat_dense(20, 1000);
    assert!(xml.len() > 2 << 20);
    for chunked in [false, true] {
        let request = api
            .request(
                reqwest::Method::POST,
                &format!("/api/v1/videos/{video}/scene/cvat?version=0"),
            )
            .header("content-type", "application/xml");
        // Declared up front, and streamed without a length, which is counted as it comes.
        let request = if chunked {
            let chunks: Vec<Result<Vec<u8>, std::io::Error>> = xml
                .as_bytes()
                .chunks(64 * 1024)
                .map(|c| Ok(c.to_vec()))
                .collect();
            request.body(reqwest::Body::wrap_stream(futures_util::stream::iter(
                chunks,
            )))
        } else {
            request.body(xml.clone())
        };
        let (status, body) = crate::helpers::json(request.send().await.unwrap()).await;
        assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
        let text = message(&body);
        assert!(
            text.contains("1.0 MiB") && text.contains("--max-upload-bytes"),
            "{text}"
        );
    }
    let (_, saved) = api.get(&format!("/api/v1/videos/{video}/scene")).await;
    assert_eq!(saved["version"], 0, "nothing was imported");
    // A multipart upload (an EyeLink file) is answered the same way.
    let fields = [
        ("participant_code", "C01".to_owned()),
        ("video", video.to_string()),
    ];
    let asc = vec![b'1'; 2 << 20];
    let (status, body) = crate::recordings::import(&api, asc, "C01.asc", &fields).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    assert!(message(&body).contains("--max-upload-bytes"), "{body}");
    assert!(app.stored_files().iter().all(|f| !f.contains("/data/tmp/")));
}

/// Every save is kept: the autosave's edits of a minute as one version, each PUT, import
/// and restore as its own. A PUT of an empty scene wipes nothing for good: the version
/// before it reads back, exports as CVAT XML and is restored as a new version.
#[tokio::test]
async fn every_saved_version_is_kept_and_any_one_is_restored_as_a_new_version() {
    let app = crate::helpers::spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let scene = format!("/api/v1/videos/{video}/scene");
    let first = json!({"tracks": [{"slot": "person1.body", "keyframes": [
        {"frame": 0, "x": 10, "y": 10, "w": 50, "h": 90}]}]});
    assert_eq!(
        api.put(&scene, json!({"version": 0, "scene": first}))
            .await
            .0,
        StatusCode::OK
    );
    // Two autosave edits within the minute: one version.
    for (version, frame) in [(1, 20), (2, 40)] {
        let edit = json!({"version": version, "edits": [{"op": "set_keyframe", "slot": "person1.body",
            "keyframe": {"frame": frame, "x": 20, "y": 10, "w": 50, "h": 90}}]});
        let (status, body) = crate::helpers::json(
            api.request(reqwest::Method::PATCH, &scene)
                .json(&edit)
                .send()
                .await
                .unwrap(),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{body}");
    }
    // One request wipes the scene.
    let (status, _) = api
        .put(&scene, json!({"version": 3, "scene": {"tracks": []}}))
        .await;
    assert_eq!(status, StatusCode::OK);
    let (_, versions) = api.get(&format!("{scene}/versions")).await;
    let listed: Vec<(i64, &str, i64)> = versions
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            (
                v["version"].as_i64().unwrap(),
                v["kind"].as_str().unwrap(),
                v["keyframes"].as_i64().unwrap(),
            )
        })
        .collect();
    assert_eq!(listed, [(4, "save", 0), (3, "autosave", 3), (1, "save", 1)]);
    assert_eq!(versions[0]["saved_by"], "ada@lab.example");

    // The wiped work reads back and exports.
    let (_, kept) = api.get(&format!("{scene}/versions/3")).await;
    assert_eq!(
        kept["scene"]["tracks"][0]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    let xml = api.text(&format!("{scene}/cvat?version=3")).await;
    assert!(
        xml.contains("person1.body") && xml.matches("<box ").count() >= 3,
        "{xml}"
    );
    let (status, _) = api.get(&format!("{scene}/versions/2")).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "absorbed into version 3");

    // Restored as version 5; versions 1–4 stay.
    let (status, restored) = api
        .post(&format!("{scene}/versions/3/restore"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{restored}");
    assert_eq!(restored["version"], 5);
    let (_, now) = api.get(&scene).await;
    assert_eq!(
        (now["version"].clone(), now["scene"].clone()),
        (json!(5), kept["scene"].clone())
    );
    let (_, versions) = api.get(&format!("{scene}/versions")).await;
    assert_eq!(versions.as_array().unwrap().len(), 4);
    assert_eq!(
        (
            versions[0]["kind"].as_str(),
            versions[0]["keyframes"].as_i64()
        ),
        (Some("restore"), Some(3))
    );

    // An autosave after a minute, or by someone else, starts a version of its own.
    app.execute("UPDATE scene_versions SET started_at = started_at - 61")
        .await;
    for version in [5, 6] {
        let edit = json!({"version": version, "edits": [{"op": "delete_keyframe", "slot": "person1.body", "frame": 40 - 20 * (version - 5)}]});
        let response = api
            .request(reqwest::Method::PATCH, &scene)
            .json(&edit)
            .send()
            .await
            .unwrap();
        assert_eq!(response.status(), StatusCode::OK);
        app.execute("UPDATE scene_versions SET started_at = started_at - 61")
            .await;
    }
    let (_, versions) = api.get(&format!("{scene}/versions")).await;
    assert_eq!(versions.as_array().unwrap().len(), 6);
    let (status, _) = api
        .post(&format!("{scene}/versions/99/restore"), json!({}))
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

/// Two annotations of one video (two kept versions: the second shifts the body's box 20 px
/// and starts it 10 frames late, and says the person speaks for a stretch): the agreement
/// gives the overlap, the presence κ, the centre distance in pixels and degrees, and the
/// states' κ that the perturbation implies.
#[tokio::test]
async fn two_annotations_agree_as_far_as_their_boxes_and_states_do() {
    let app = spawn_app().await;
    let (api, _, _, video) = crate::recordings::paper_setup(&app).await;
    let path = format!("/api/v1/videos/{video}/scene");
    let body = |x: f64, from: u32| json!([{"frame": from, "x": x, "y": 100, "w": 100, "h": 200}, {"frame": 60, "outside": true}]);
    let first = json!({"tracks": [{"slot": "person1.body", "keyframes": body(100.0, 0)}],
        "states": [{"person": 1, "keyframes": [{"frame": 0, "distance_m": 2.0}]}]});
    let second = json!({"tracks": [{"slot": "person1.body", "keyframes": body(120.0, 10)}],
        "states": [{"person": 1, "keyframes": [{"frame": 0, "distance_m": 2.5}, {"frame": 30, "distance_m": 2.5, "speaking": true}, {"frame": 40, "distance_m": 2.5}]}]});
    assert_eq!(
        api.put(&path, json!({"version": 0, "scene": first}))
            .await
            .0,
        StatusCode::OK
    );
    assert_eq!(
        api.put(&path, json!({"version": 1, "scene": second}))
            .await
            .0,
        StatusCode::OK
    );
    let (status, agreement) = api
        .get(&format!("/api/v1/videos/{video}/scene/agreement?a=1&b=2"))
        .await;
    assert_eq!(status, StatusCode::OK, "{agreement}");
    assert_eq!(
        agreement["recordings"],
        json!([]),
        "no recordings of the video yet"
    );
    let slot = &agreement["scene"]["slots"][0];
    assert_eq!(slot["slot"], "person1.body");
    assert_eq!(
        (slot["both"].as_u64(), slot["either"].as_u64()),
        (Some(50), Some(10))
    );
    assert_eq!(slot["neither"].as_u64(), Some(3600 - 60));
    assert!((slot["iou_mean"].as_f64().unwrap() - 80.0 / 120.0).abs() < 1e-6);
    assert!((slot["centre_px_mean"].as_f64().unwrap() - 20.0).abs() < 1e-6);
    // 20 px of a 1920-px video across a 531 mm screen at 600 mm: 2·atan(265.5/600)/1920 per px.
    let per_px = 2.0 * (265.5f64).atan2(600.0).to_degrees() / 1920.0;
    assert!((slot["centre_deg_mean"].as_f64().unwrap() - 20.0 * per_px).abs() < 1e-9);
    // Presence over 3,600 frames: 3,590 agree; chance 1 − 60/3600 − 50/3600 + 2·(60·50)/3600².
    let (pa, pb) = (60.0 / 3600.0, 50.0 / 3600.0);
    let chance = pa * pb + (1.0 - pa) * (1.0 - pb);
    let kappa = (3590.0 / 3600.0 - chance) / (1.0 - chance);
    assert!((slot["presence_kappa"].as_f64().unwrap() - kappa).abs() < 1e-9);
    let person = &agreement["scene"]["persons"][0];
    assert_eq!(
        person["frames"].as_u64(),
        Some(50),
        "present in both from frame 10 to 59"
    );
    // Speaking in one for 10 of the 50 frames, never in the other: κ = 0.
    assert!(person["speaking_kappa"].as_f64().unwrap().abs() < 1e-12);
    assert!((person["distance_mean_abs_m"].as_f64().unwrap() - 0.5).abs() < 1e-6);
    let (status, _) = api
        .get(&format!("/api/v1/videos/{video}/scene/agreement?a=1&b=9"))
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    // A third annotation, like the first: Fleiss' κ of presence over the three.
    assert_eq!(
        api.put(&path, json!({"version": 2, "scene": first}))
            .await
            .0,
        StatusCode::OK
    );
    let (status, many) = api
        .get(&format!(
            "/api/v1/videos/{video}/scene/agreement/many?versions=1,2,3"
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{many}");
    assert_eq!(many["annotations"], 3);
    assert_eq!(many["presence"][0][0], "person1.body");
    let fleiss = many["presence"][0][1].as_f64().unwrap();
    assert!(fleiss > 0.8 && fleiss < 1.0, "{fleiss}");
    assert!(many["persons"][0]["distance_alpha"].as_f64().is_some());
    let (status, _) = api
        .get(&format!(
            "/api/v1/videos/{video}/scene/agreement/many?versions=1,2"
        ))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
}

/// Downstream, on the demo: a second annotation of a video whose boxes are shifted 40 px
/// changes some frames' labels and none when a version is compared with itself; the
/// metrics come under both.
#[tokio::test]
async fn the_annotators_choice_is_measured_in_changed_frame_labels() {
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let (_, videos) = api.get(&format!("/api/v1/studies/{study}/videos")).await;
    let video = videos[0]["id"].as_i64().unwrap();
    let path = format!("/api/v1/videos/{video}/scene");
    let (_, current) = api.get(&path).await;
    let version = current["version"].as_i64().unwrap();
    let mut shifted = current["scene"].clone();
    for track in shifted["tracks"].as_array_mut().unwrap() {
        for k in track["keyframes"].as_array_mut().unwrap() {
            // 40 px right, as far as the frame allows.
            if let (Some(x), Some(w)) = (k["x"].as_f64(), k["w"].as_f64()) {
                k["x"] = json!((x + 40.0).min(640.0 - w));
            }
        }
    }
    let (status, saved) = api
        .put(&path, json!({"version": version, "scene": shifted}))
        .await;
    assert_eq!(status, StatusCode::OK, "{saved}");
    let later = saved["version"].as_i64().unwrap();
    let (_, same) = api
        .get(&format!(
            "/api/v1/videos/{video}/scene/agreement?a={version}&b={version}"
        ))
        .await;
    assert_eq!(same["recordings"].as_array().unwrap().len(), 24);
    assert_eq!(same["differ_l13"].as_f64(), Some(0.0));
    let (status, moved) = api
        .get(&format!(
            "/api/v1/videos/{video}/scene/agreement?a={version}&b={later}"
        ))
        .await;
    assert_eq!(status, StatusCode::OK);
    let (l5, l13) = (
        moved["differ_l5"].as_f64().unwrap(),
        moved["differ_l13"].as_f64().unwrap(),
    );
    assert!(l5 > 0.0 && l13 >= l5 && l13 < 1.0, "L5 {l5}, L13 {l13}");
    let first = &moved["recordings"][0];
    assert_eq!(first["max_label_frame"].as_array().unwrap().len(), 2);
    let body = moved["scene"]["slots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["slot"] == "person1.body")
        .unwrap()
        .clone();
    assert!(
        (body["centre_px_mean"].as_f64().unwrap() - 40.0).abs() < 1e-3,
        "{body}"
    );
    assert!(body["iou_mean"].as_f64().unwrap() < 1.0);
}

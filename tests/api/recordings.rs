//! Importing EyeLink files into a study: frames on the sample clock, duplicates, bad files,
//! several videos in one file, and the pages that show the result.

use gazelab::eyelink::writer::{example_gaze, example_session, write_asc};
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::fixtures::{fixture, two_block_session};
use crate::helpers::{Api, TestApp, fixture_video, message, spawn_app};

/// A study with one participant and a video described as the paper's stimulus
/// (1920×1080, 30 fps, 3,600 frames).
pub(crate) async fn paper_setup(app: &TestApp) -> (Api, i64, i64, i64) {
    let (api, study) = app.experimenter_study().await;
    let (participant, video) = paper_participant_and_video(&api, study).await;
    (api, study, participant, video)
}

/// Participant C01 and a video of the paper's size in `study`; their ids.
pub(crate) async fn paper_participant_and_video(api: &Api, study: i64) -> (i64, i64) {
    let p = api
        .post(
            &format!("/api/v1/studies/{study}/participants"),
            json!({"code": "C01", "group": "child"}),
        )
        .await
        .1;
    let video = api
        .upload(study, fixture_video(), &[("title", "Animation")])
        .await
        .1["id"]
        .as_i64()
        .unwrap();
    let paper = json!({"title": "Animation", "kind": "animation", "width": 1920, "height": 1080, "fps": 30.0, "frame_count": 3600});
    assert_eq!(
        api.put(&format!("/api/v1/videos/{video}"), paper).await.0,
        StatusCode::OK
    );
    (p["id"].as_i64().unwrap(), video)
}

pub(crate) async fn import(
    api: &Api,
    file: Vec<u8>,
    name: &str,
    fields: &[(&str, String)],
) -> (StatusCode, Value) {
    let mut form = reqwest::multipart::Form::new();
    for (k, v) in fields {
        form = form.text(k.to_string(), v.clone());
    }
    form = form.part(
        "file",
        reqwest::multipart::Part::bytes(file).file_name(name.to_owned()),
    );
    post_recording(api, form).await
}

/// Posts an upload form to `POST /api/v1/recordings`.
pub(crate) async fn post_recording(
    api: &Api,
    form: reqwest::multipart::Form,
) -> (StatusCode, Value) {
    let response = api
        .request(reqwest::Method::POST, "/api/v1/recordings")
        .multipart(form)
        .send()
        .await
        .unwrap();
    crate::helpers::json(response).await
}

/// Imports [`example_session`] of `seconds` as `C01.asc`; answers the recording's id.
pub(crate) async fn import_example(api: &Api, participant: i64, video: i64, seconds: f64) -> i64 {
    let asc = write_asc(&example_session(seconds, 1000.0, 30.0));
    let (status, body) = import(
        api,
        asc,
        "C01.asc",
        &[
            ("participant", participant.to_string()),
            ("video", video.to_string()),
        ],
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    body["recordings"][0].as_i64().unwrap()
}

/// A file whose timestamps jump 500 ms (dropped sample lines): the frames after the hole
/// keep their own samples, the hole's frames are missing, and the quality page says so.
#[tokio::test]
async fn samples_after_dropped_lines_stay_on_their_frames_and_the_gap_is_reported() {
    let app = spawn_app().await;
    let (api, _, participant, video) = paper_setup(&app).await;
    let (status, body) = import(
        &api,
        fixture("eyelink/generated/binocular_1000hz_500ms_dropped.asc"),
        "C01.asc",
        &[
            ("participant", participant.to_string()),
            ("video", video.to_string()),
        ],
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let id = body["recordings"][0].as_i64().unwrap();
    let (_, frames) = api.get(&format!("/api/v1/recordings/{id}/frames")).await;
    let xs = frames["x"].as_array().unwrap();
    // 2.0–2.5 s are frames 60–74; the data ends at 6 s (frame 180).
    let mut after = 0;
    for (k, x) in xs.iter().enumerate().take(180) {
        if let Some(x) = x.as_f64() {
            assert!(!(60..75).contains(&k), "frame {k} inside the hole has gaze");
            assert_eq!(x, f64::from(example_gaze(k).0), "frame {k}");
            after += usize::from(k >= 75);
        }
    }
    assert!(after > 90, "{after} frames with gaze after the hole");
    let (_, rec) = api.get(&format!("/api/v1/recordings/{id}")).await;
    assert_eq!(
        rec["gaps"],
        json!([{"at_ms": 2000.0, "duration_ms": 500.0, "samples": 500},
               {"at_ms": 6500.0, "duration_ms": 113500.0, "samples": 113500, "end": true}]),
        "{rec}"
    );
    let page = api.text(&format!("/recordings/{id}")).await;
    assert!(
        page.contains("1 gap(s) in the timestamps, 500 samples missing, the longest 500 ms (at 2.0 s for 500 ms)")
            && page.contains("The samples end 6.5 s into the video, 113.5 s before its end"),
        "{page}"
    );
}

#[tokio::test]
async fn a_two_minute_1000_hz_recording_becomes_3600_frames_on_the_sample_clock() {
    let app = spawn_app().await;
    let (api, study, participant, video) = paper_setup(&app).await;
    let id = import_example(&api, participant, video, 120.0).await;

    let (_, frames) = api.get(&format!("/api/v1/recordings/{id}/frames")).await;
    assert_eq!(frames["frame_count"], 3600);
    let (xs, ys) = (
        frames["x"].as_array().unwrap(),
        frames["y"].as_array().unwrap(),
    );
    // Each frame's samples all look at that frame's point, and consecutive frames' points
    // differ: a frame that took one sample of a neighbour (34/33/33 instead of 33/33/34)
    // would not average to its own point.
    let mut missing = 0;
    for k in 0..3600 {
        match (xs[k].as_f64(), ys[k].as_f64()) {
            (Some(x), Some(y)) => {
                let (ex, ey) = example_gaze(k);
                assert!(
                    (x - f64::from(ex)).abs() < 1e-3 && (y - f64::from(ey)).abs() < 1e-3,
                    "frame {k}: ({x}, {y}) ≠ {:?}",
                    (ex, ey)
                );
            }
            _ => missing += 1,
        }
    }
    // A 150 ms blink every 4 s blanks 4 or 5 frames of the 120 per 4 s: 30 blinks.
    assert!(
        (30 * 4..=30 * 5).contains(&missing),
        "{missing} missing frames"
    );

    let (_, rec) = api.get(&format!("/api/v1/recordings/{id}")).await;
    assert_eq!(
        (
            rec["samples"].as_i64(),
            rec["blinks"].as_i64(),
            rec["eyes"].as_str()
        ),
        (Some(121_000), Some(60), Some("LR"))
    );
    assert_eq!(
        rec["eye_used"], "right",
        "the better-validated eye (0.32° against 0.41°)"
    );
    assert_eq!(rec["validation_avg_deg"].as_f64(), Some(0.32));
    assert_eq!(rec["valid_frames"].as_i64(), Some(3600 - missing as i64));
    assert!(
        rec["onset_source"]
            .as_str()
            .unwrap()
            .contains("VIDEO_START")
    );
    // The onset said as time into the recording: VIDEO_START at 1,000,500 ms, the block's
    // START at 1,000,000 ms on the tracker's clock.
    assert_eq!(rec["block_start_time"].as_f64(), Some(1_000_000.0));
    let page = api.text(&format!("/recordings/{id}")).await;
    assert!(
        page.contains("0.5 s after the recording started") && !page.contains(">at 1000500"),
        "{page}"
    );
    assert!(
        rec["settings_json"]
            .as_str()
            .unwrap()
            .contains("\"min_valid\":0.5"),
        "the rule is stored with the result"
    );

    let csv = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/recordings/{id}/frames?format=csv"),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let (ex, ey) = example_gaze(1);
    assert!(csv.starts_with("frame,x,y,valid\n0,"));
    assert!(
        csv.contains(&format!("\n1,{ex:.2},{ey:.2},1.000\n")),
        "{}",
        &csv[..200]
    );
    assert_eq!(csv.lines().count(), 3601);

    let list = api
        .get(&format!("/api/v1/studies/{study}/recordings"))
        .await
        .1;
    assert_eq!(list.as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn the_same_file_twice_is_a_conflict_that_links_the_existing_recording() {
    let app = spawn_app().await;
    let (api, _, participant, video) = paper_setup(&app).await;
    let asc = write_asc(&example_session(2.0, 1000.0, 30.0));
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
    ];
    let first = import(&api, asc.clone(), "C01.asc", &fields).await.1["recordings"][0]
        .as_i64()
        .unwrap();
    let (status, body) = import(&api, asc.clone(), "copy.asc", &fields).await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert!(
        message(&body).contains(&format!("/recordings/{first}")),
        "{body}"
    );
    // The same recording in other bytes: gzipped, and with CRLF line endings (as a copy
    // through Windows gives it), each found by what it holds.
    let gzipped = crate::abuse::gzip(&asc);
    let crlf = String::from_utf8(asc.clone())
        .unwrap()
        .replace('\n', "\r\n")
        .into_bytes();
    for (bytes, name) in [(gzipped, "C01.asc.gz"), (crlf, "C01-windows.asc")] {
        let (status, body) = import(&api, bytes, name, &fields).await;
        assert_eq!(status, StatusCode::CONFLICT, "{name}: {body}");
        assert!(
            message(&body).contains(&format!("/recordings/{first}")),
            "{name}: {body}"
        );
    }
    assert_eq!(app.count("recordings").await, 1);
}

#[tokio::test]
async fn a_broken_file_is_refused_whole_and_leaves_nothing_behind() {
    let app = spawn_app().await;
    let (api, _, participant, video) = paper_setup(&app).await;
    let files_before = app.stored_files();
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
    ];
    let text = String::from_utf8(write_asc(&example_session(2.0, 1000.0, 30.0))).unwrap();
    let cut = text.find("\n1001500\t").unwrap() + 14;
    let (status, body) = import(&api, text.as_bytes()[..cut].to_vec(), "cut.asc", &fields).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        message(&body).starts_with("file cannot be read: line "),
        "{body}"
    );
    let (status, body) = import(
        &api,
        b"SR_RESEARCH_COMBFILE\0\0\0binary".to_vec(),
        "C01.edf",
        &fields,
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&body).contains("convert it with edf2asc first"));
    let no_onset = text.replace("VIDEO_START example", "SOMETHING_ELSE");
    let (status, body) = import(&api, no_onset.into_bytes(), "C01.asc", &fields).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(message(&body).contains("have a video onset"), "{body}");
    assert_eq!(
        (
            app.count("recordings").await,
            app.count("gaze_frames").await
        ),
        (0, 0)
    );
    assert_eq!(
        app.stored_files(),
        files_before,
        "no file of a refused import stays"
    );
}

#[tokio::test]
async fn a_file_with_two_blocks_maps_each_block_to_its_video() {
    let app = spawn_app().await;
    let (api, study, participant, first) = paper_setup(&app).await;
    let second = api
        .upload(
            study,
            fixture_video(),
            &[("title", "Live action"), ("kind", "live_action")],
        )
        .await;
    // Identical content is stored once; the second video row reuses the file.
    let second = second.1["id"].as_i64().unwrap();
    let settings =
        json!({"onset": {"patterns": ["NO_SUCH_MESSAGE"], "fallback_offset_ms": 0.0}}).to_string();
    let fields = [
        ("participant", participant.to_string()),
        ("video", format!("{first},{second}")),
        ("settings", settings),
    ];
    let two = fixture("eyelink/generated/right_500hz_two_blocks_crlf.asc");
    let (status, body) = import(&api, two, "0001.asc", &fields).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let ids: Vec<i64> = body["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    assert_eq!(ids.len(), 2);
    let a = api.get(&format!("/api/v1/recordings/{}", ids[0])).await.1;
    let b = api.get(&format!("/api/v1/recordings/{}", ids[1])).await.1;
    assert_eq!(
        (a["video_id"].as_i64(), a["block_index"].as_i64()),
        (Some(first), Some(0))
    );
    assert_eq!(
        (b["video_id"].as_i64(), b["block_index"].as_i64()),
        (Some(second), Some(1))
    );
    let blocks = two_block_session().blocks;
    assert_eq!(
        (a["samples"].as_i64(), b["samples"].as_i64()),
        (
            Some(blocks[0].samples() as i64),
            Some(blocks[1].samples() as i64)
        )
    );
}

#[tokio::test]
async fn participants_are_found_by_code_and_other_studies_stay_closed() {
    let app = spawn_app().await;
    let (api, _, _, video) = paper_setup(&app).await;
    let settings =
        json!({"onset": {"patterns": ["VIDEO_START"], "fallback_offset_ms": 0.0}}).to_string();
    let fields = [
        ("participant_code", "C01".to_owned()),
        ("video", video.to_string()),
        ("settings", settings.clone()),
    ];
    let (status, body) = import(
        &api,
        fixture("eyelink/generated/binocular_1000hz.asc"),
        "C01.asc",
        &fields,
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let id = body["recordings"][0].as_i64().unwrap();
    let rec = api.get(&format!("/api/v1/recordings/{id}")).await.1;
    assert_eq!(
        (rec["rate_hz"].as_f64(), rec["eyes"].as_str()),
        (Some(1000.0), Some("LR"))
    );

    let outsider = app
        .add_user("eve@lab.example", gazelab::account::Role::Experimenter)
        .await;
    let outsider = app.api_as(&outsider).await;
    assert_eq!(
        outsider.get(&format!("/api/v1/recordings/{id}")).await.0,
        StatusCode::NOT_FOUND
    );
    let fields = [
        ("participant_code", "C01".to_owned()),
        ("video", video.to_string()),
        ("settings", settings),
    ];
    let two = fixture("eyelink/generated/right_500hz_two_blocks_crlf.asc");
    let (status, _) = import(&outsider, two, "x.asc", &fields).await;
    assert_eq!(
        status,
        StatusCode::NOT_FOUND,
        "a foreign participant is not found"
    );
}

#[tokio::test]
async fn the_quality_page_plots_gaze_and_the_study_list_flags_poor_recordings() {
    let app = spawn_app().await;
    let (api, study, participant, video) = paper_setup(&app).await;
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
    ];
    let id = import(
        &api,
        write_asc(&example_session(120.0, 1000.0, 30.0)),
        "C01.asc",
        &fields,
    )
    .await
    .1["recordings"][0]
        .as_i64()
        .unwrap();
    let browser = app.login("ada@lab.example").await;
    let page = browser
        .get(&format!("/recordings/{id}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        page.contains(r#"<path class="gx" d="M"#),
        "a gaze x line is drawn"
    );
    assert_eq!(
        page.matches(r#"<rect class="gap""#).count(),
        30,
        "one shaded band per blink"
    );
    assert!(page.contains("<svg class=\"heat\"") && page.contains("fill-opacity"));
    assert!(page.contains("0.32° average"));

    let strict = json!({"min_valid": 1.0}).to_string();
    let text = String::from_utf8(write_asc(&example_session(120.0, 1000.0, 30.0)))
        .unwrap()
        .replace("VIDEO_START example", "VIDEO_START again");
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
        ("settings", strict),
    ];
    assert_eq!(
        import(&api, text.into_bytes(), "C01b.asc", &fields).await.0,
        StatusCode::CREATED
    );
    let list = browser
        .get(&format!("/studies/{study}/recordings"))
        .await
        .text()
        .await
        .unwrap();
    assert_eq!(
        list.matches("class=\"flagged\"").count(),
        0,
        "blinks alone do not make a poor recording"
    );
    assert_eq!(list.matches("<span class=\"ok\">good</span>").count(), 2);
}

/// Forms that are not ours: thousands of small fields, megabytes of text besides the file,
/// two files in one upload. Each is refused as it arrives, chunked or not, with nothing kept.
#[tokio::test]
async fn hostile_multipart_forms_are_refused_and_leave_nothing_behind() {
    let app = spawn_app().await;
    let (api, _, participant, video) = paper_setup(&app).await;
    let files_before = app.stored_files();
    let asc = write_asc(&example_session(1.0, 1000.0, 30.0));
    let base = || {
        reqwest::multipart::Form::new()
            .text("participant", participant.to_string())
            .text("video", video.to_string())
    };
    let many = (0..5000).fold(base(), |f, i| f.text(format!("x{i}"), "y"));
    let wordy = (0..8).fold(base(), |f, i| {
        f.text(format!("note{i}"), "z".repeat(60 * 1024))
    });
    let twice = base()
        .part(
            "file",
            reqwest::multipart::Part::bytes(asc.clone()).file_name("C01.asc"),
        )
        .part(
            "file",
            reqwest::multipart::Part::bytes(asc.clone()).file_name("C02.asc"),
        );
    for (form, status, says) in [
        (many, StatusCode::PAYLOAD_TOO_LARGE, "more than 100 fields"),
        (wordy, StatusCode::PAYLOAD_TOO_LARGE, "256 KiB in all"),
        (twice, StatusCode::UNPROCESSABLE_ENTITY, "given twice"),
    ] {
        let (got, body) = post_recording(&api, form).await;
        assert_eq!(got, status, "{body}");
        assert!(message(&body).contains(says), "{body}");
    }
    assert_eq!(app.count("recordings").await, 0);
    assert_eq!(app.stored_files(), files_before, "no file was kept");
    let health = reqwest::get(app.url("/healthz")).await.unwrap();
    assert_eq!(health.status(), StatusCode::OK);
}

/// The same content uploaded by four clients at once, fifty rounds, while the recordings of
/// that content's earlier round are deleted (and their files collected): the uploads that
/// lose (409, the file is in the study already) give their files back, and yet every
/// committed row keeps its file, byte for byte.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_identical_uploads_and_deletes_never_leave_a_row_without_its_file() {
    let app = spawn_app().await;
    let (api, study, participant, video) = paper_setup(&app).await;
    let text = String::from_utf8(write_asc(&example_session(0.5, 1000.0, 30.0))).unwrap();
    let fields = [
        ("participant", participant.to_string()),
        ("video", video.to_string()),
    ];
    let (mut created, mut refused) = (0, 0);
    for round in 0..50 {
        // Ten contents, each uploaded again every tenth round.
        let content = text.replace(
            "VIDEO_START example",
            &format!("VIDEO_START take {}", round % 10),
        );
        let name = format!("take{}.asc", round % 10);
        let (_, listed) = api
            .get(&format!("/api/v1/studies/{study}/recordings"))
            .await;
        let earlier: Vec<i64> = listed
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["original_name"] == name.as_str())
            .map(|r| r["id"].as_i64().unwrap())
            .collect();
        let mut tasks = Vec::new();
        for _ in 0..4 {
            let (api, content, name, fields) =
                (api.clone(), content.clone(), name.clone(), fields.clone());
            tasks.push(tokio::spawn(async move {
                import(&api, content.into_bytes(), &name, &fields).await.0
            }));
        }
        let deleter = {
            let api = api.clone();
            tokio::spawn(async move {
                for id in earlier {
                    api.request(reqwest::Method::DELETE, &format!("/api/v1/recordings/{id}"))
                        .send()
                        .await
                        .unwrap();
                }
            })
        };
        for t in tasks {
            match t.await.unwrap() {
                StatusCode::CREATED => created += 1,
                StatusCode::CONFLICT => refused += 1,
                other => panic!("round {round}: {other}"),
            }
        }
        deleter.await.unwrap();
    }
    // A round creates at most one recording, none when its content's earlier take was not
    // deleted yet as its uploads looked; the other uploads are refused whole.
    assert!(
        created > 10 && created + refused == 200 && refused >= 150,
        "{created} created, {refused} refused"
    );
    let rows: Vec<String> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT blob_sha256 FROM recordings UNION SELECT sha256 FROM blobs"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    assert!(!rows.is_empty());
    for sha in rows {
        let bytes = std::fs::read(app.store.blobs.path_of(&sha).unwrap())
            .unwrap_or_else(|e| panic!("the file of committed blob {sha} is missing: {e}"));
        assert_eq!(
            format!("{:x}", <sha2::Sha256 as sha2::Digest>::digest(&bytes)),
            sha
        );
    }
    assert_eq!(app.count("blob_holds").await, 0, "every hold ended");
}

/// Deleting a video or participant that has recordings asks first: the API answers 409
/// naming what would go unless `?cascade=true`; the page shows the counts and deletes only
/// from its confirmation form. Nothing goes before that.
#[tokio::test]
async fn deleting_a_video_or_participant_with_recordings_says_what_goes_and_asks_first() {
    let app = spawn_app().await;
    let (api, study, participant, video) = paper_setup(&app).await;
    import_example(&api, participant, video, 5.0).await;
    let scene = format!("/api/v1/videos/{video}/scene");
    let boxes = json!({"tracks": [{"slot": "box", "keyframes": [{"frame": 0, "x": 1, "y": 1, "w": 5, "h": 5}]}]});
    api.put(&scene, json!({"version": 0, "scene": boxes})).await;

    let (status, body) = crate::helpers::json(
        api.request(reqwest::Method::DELETE, &format!("/api/v1/videos/{video}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(
        message(&body).contains("1 recording, 1 annotated keyframe, 1 saved annotation version")
            && message(&body).contains("?cascade=true"),
        "{body}"
    );
    let (status, body) = crate::helpers::json(
        api.request(
            reqwest::Method::DELETE,
            &format!("/api/v1/participants/{participant}"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert!(message(&body).contains("1 recording"), "{body}");
    assert_eq!(
        (app.count("videos").await, app.count("recordings").await),
        (1, 1)
    );

    // The page: the counts first, the delete only from the confirmation's form.
    app.add_user("ada2@lab.example", gazelab::account::Role::Admin)
        .await;
    let browser = app.login("ada2@lab.example").await;
    let page = browser.get(&format!("/videos/{video}/delete")).await;
    assert_eq!(page.status(), StatusCode::OK);
    let html = page.text().await.unwrap();
    let listed = crate::helpers::between(&html, r#"<ul id="dependents">"#, "</ul>");
    assert!(listed.contains("<strong>1</strong> recording"), "{listed}");
    assert!(
        listed.contains("<strong>1</strong> annotated keyframe"),
        "{listed}"
    );
    let refused = browser
        .submit(&format!("/videos/{video}/delete"), &[])
        .await;
    assert_eq!(refused.status(), StatusCode::CONFLICT);
    assert_eq!(app.count("recordings").await, 1);
    let done = browser
        .submit(&format!("/videos/{video}/delete"), &[("cascade", "true")])
        .await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        (app.count("videos").await, app.count("recordings").await),
        (0, 0)
    );
    assert_eq!(app.count("scene_versions").await, 0);

    // Without dependents now: the participant goes without asking; the study stays.
    assert_eq!(
        api.delete(&format!("/api/v1/participants/{participant}"))
            .await,
        StatusCode::NO_CONTENT
    );
    let (status, _) = api.get(&format!("/api/v1/studies/{study}")).await;
    assert_eq!(status, StatusCode::OK);
}

/// The study's recordings list sums up what it shows, filters by group, video and quality,
/// and sorts by a column; the participant code leads to the participant, the quality to the
/// recording's page.
#[tokio::test]
async fn the_recordings_list_filters_sorts_and_sums_up() {
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let browser = app
        .try_login(gazelab::demo::DEMO_EMAIL, gazelab::demo::DEMO_PASSWORD)
        .await
        .unwrap();
    let all: Vec<Value> = api
        .get(&format!("/api/v1/studies/{study}/recordings"))
        .await
        .1
        .as_array()
        .unwrap()
        .clone();
    let page = |query: String| {
        let browser = &browser;
        async move {
            browser
                .get(&format!("/studies/{study}/recordings{query}"))
                .await
                .text()
                .await
                .unwrap()
        }
    };
    let everything = page(String::new()).await;
    let people: std::collections::BTreeSet<i64> = all
        .iter()
        .map(|r| r["participant_id"].as_i64().unwrap())
        .collect();
    assert!(
        everything.contains(&format!(
            "{} recording(s) of {} participant(s) on 2 video(s)",
            all.len(),
            people.len()
        )),
        "{}",
        crate::helpers::between(&everything, "<p id=\"summary\"", "</p>")
    );
    let first = &all[0];
    assert!(everything.contains(&format!(
        "<a href=\"/participants/{}/edit\" title=\"the participant\">{}</a>",
        first["participant_id"],
        first["participant_code"].as_str().unwrap()
    )));
    assert!(everything.contains(&format!(
        "<a class=\"quality\" href=\"/recordings/{}\">",
        first["id"]
    )));

    // Children only: every row a child's, the summary of those alone.
    let children = page("?group=child".into()).await;
    let rows = children.matches("<tr").count() - 1;
    let expected = all
        .iter()
        .filter(|r| r["participant_group"] == "child")
        .count();
    assert_eq!(rows, expected, "one row per child's recording");
    assert!(children.contains(&format!("(of {})", all.len())));

    // Sorted by valid frames: the fewest first.
    let sorted = page("?sort=valid".into()).await;
    let order: Vec<i64> = sorted
        .split("<a class=\"quality\" href=\"/recordings/")
        .skip(1)
        .map(|s| s.split('"').next().unwrap().parse().unwrap())
        .collect();
    let share = |id: i64| {
        let r = all.iter().find(|r| r["id"] == id).unwrap();
        r["valid_frames"].as_f64().unwrap() / r["frame_count"].as_f64().unwrap()
    };
    assert_eq!(order.len(), all.len());
    assert!(
        order.windows(2).all(|w| share(w[0]) <= share(w[1])),
        "{order:?}"
    );
}

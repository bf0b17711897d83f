//! Gaze labels, metrics and comparisons on the demo's synthetic study, whose truth is known.

use gazelab::app::labels;
use gazelab::gaze::labels::{Label, LabelSet};
use gazelab::synth;

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::spawn_app;

/// The labels of every recording agree with the generator's truth on at least 95 % of the
/// frames where both have a target (L5 and L13).
#[tokio::test]
async fn labels_recover_the_synthetic_truth() {
    let app = spawn_app().await;
    let study = gazelab::demo::seed(&app.store).await.unwrap();
    let truth = synth::generate(&synth::fixture_settings());
    let recordings = gazelab::store::recordings::list(&app.store.db, study)
        .await
        .unwrap();
    assert_eq!(recordings.len(), 48);
    let (mut agree5, mut agree13, mut total) = (0usize, 0usize, 0usize);
    for r in &recordings {
        let labelled = labels::recording_labels(&app.store, r.id).await.unwrap();
        let p = truth
            .participants
            .iter()
            .find(|p| p.code == r.participant_code)
            .unwrap();
        let v = usize::from(labelled.video.title.starts_with("Live"));
        let t = &p.truth[v];
        let (mut a5, mut a13, mut n) = (0, 0, 0);
        for (k, label) in labelled.labels.iter().enumerate() {
            let (Label::Slot(got), Some(want), true) = (label, t.slot[k], t.valid[k]) else {
                continue;
            };
            n += 1;
            a5 += usize::from(LabelSet::L5.index(*got) == LabelSet::L5.index(want));
            a13 += usize::from(*got == want);
        }
        assert!(
            n > 2000,
            "{} has only {n} comparable frames",
            r.participant_code
        );
        assert!(
            a5 as f64 / n as f64 >= 0.95,
            "{} on video {}: {a5} of {n}",
            r.participant_code,
            r.video_title
        );
        (agree5, agree13, total) = (agree5 + a5, agree13 + a13, total + n);
    }
    let (s5, s13) = (agree5 as f64 / total as f64, agree13 as f64 / total as f64);
    eprintln!("agreement with the truth: L5 {s5:.4}, L13 {s13:.4} over {total} frames");
    assert!(s5 >= 0.95 && s13 >= 0.95, "L5 {s5}, L13 {s13}");
}

/// On the demo study, the API's metrics and comparisons show the paper's direction of
/// effects: children shift more and dwell shorter than adults (Welch p < 0.05).
#[tokio::test]
async fn the_demo_comparison_shows_the_papers_direction_of_effects() {
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let (status, metrics) = api.get(&format!("/api/v1/studies/{study}/metrics")).await;
    assert_eq!(status, StatusCode::OK);
    let rows = metrics["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 48);
    assert_eq!(metrics["labels"].as_array().unwrap().len(), 5);
    assert!(rows[0]["total_label_shifts"].as_u64().unwrap() > 20);
    let csv = api
        .text(&format!(
            "/api/v1/studies/{study}/metrics?format=csv&set=L13"
        ))
        .await;
    assert_eq!(csv.lines().count(), 49);
    assert!(csv.starts_with(
        "recording_id,participant,group,video_id,video,video_kind,frames,max_label_frame"
    ));
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains("share_person1_right_hand")
    );

    let videos = api.get(&format!("/api/v1/studies/{study}/videos")).await.1;
    let animation = videos
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["kind"] == "animation")
        .unwrap()["id"]
        .as_i64()
        .unwrap();
    let compare = |body: serde_json::Value| {
        let api = &api;
        async move {
            api.post(&format!("/api/v1/studies/{study}/compare"), body)
                .await
        }
    };
    let (status, c) = compare(json!({
        "a": {"group": "child", "video_id": animation},
        "b": {"group": "adult", "video_id": animation}
    }))
    .await;
    assert_eq!(status, StatusCode::OK, "{c}");
    let row = |name: &str| {
        c["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["metric"] == name)
            .unwrap()
            .clone()
    };
    let shifts = row("total_label_shifts");
    let mean = row("mean_label_frame");
    assert_eq!(shifts["result"]["test"], "welch_t");
    assert_eq!(shifts["result"]["groups"][0]["n"], 12);
    assert!(
        shifts["result"]["mean_difference"].as_f64().unwrap() > 0.0,
        "children shift more"
    );
    assert!(shifts["result"]["p"].as_f64().unwrap() < 0.05, "{shifts}");
    assert!(
        mean["result"]["mean_difference"].as_f64().unwrap() < 0.0,
        "children dwell shorter"
    );
    assert!(mean["result"]["p"].as_f64().unwrap() < 0.05, "{mean}");
    assert!(shifts["p_holm"].as_f64().unwrap() >= shifts["result"]["p"].as_f64().unwrap());

    // Animation against live action within the children, paired by participant.
    let (status, paired) = compare(json!({
        "test": "paired",
        "a": {"group": "child", "video_kind": "animation"},
        "b": {"group": "child", "video_kind": "live_action"}
    }))
    .await;
    assert_eq!(status, StatusCode::OK, "{paired}");
    assert_eq!(paired["rows"][0]["result"]["test"], "paired_t");
    assert_eq!(paired["rows"][0]["a"].as_array().unwrap().len(), 12);
    let (status, body) =
        compare(json!({"test": "paired", "a": {"group": "child"}, "b": {"group": "adult"}})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        crate::helpers::message(&body).contains("paired test needs"),
        "{body}"
    );
    let (status, body) = compare(json!({"a": {"group": "teen"}, "b": {}})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");

    // The page lays it out like the paper's Table 3, with p < 0.05 in bold, and a CSV.
    let page = api.text(&format!("/studies/{study}/compare?a_group=child&a_video={animation}&b_group=adult&b_video={animation}")).await;
    assert!(
        page.contains("Welch's t-test") && page.contains("<strong>0.0"),
        "{page}"
    );
    assert_eq!(page.matches("<svg class=\"boxplot\"").count(), 3);
    let csv = api.text(&format!("/studies/{study}/compare.csv?a_group=child&a_video={animation}&b_group=adult&b_video={animation}")).await;
    assert_eq!(csv.lines().count(), 4);
    assert!(
        csv.lines()
            .nth(2)
            .unwrap()
            .starts_with("Total Label Shifts,")
    );
}

/// Labels follow the study's rule and the scene's current version, and say which.
#[tokio::test]
async fn labels_change_with_the_rule_and_the_scene() {
    let app = spawn_app().await;
    let (api, study, participant, video) = crate::recordings::paper_setup(&app).await;
    let id = crate::recordings::import_example(&api, participant, video, 4.0).await;
    // A box over the left 500 pixels; the example's gaze moves right 7 px a frame from 100.
    let scene = format!("/api/v1/videos/{video}/scene");
    let box_at = |w: u32| json!({"tracks": [{"slot": "box", "keyframes": [{"frame": 0, "x": 0, "y": 0, "w": w, "h": 1080}]}]});
    assert_eq!(
        api.put(&scene, json!({"version": 0, "scene": box_at(500)}))
            .await
            .0,
        StatusCode::OK
    );
    let labels = format!("/api/v1/recordings/{id}/labels");
    let boxes = |l: &serde_json::Value| {
        l["frames"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|f| **f == "box")
            .count()
    };
    let (status, l) = api.get(&labels).await;
    assert_eq!(status, StatusCode::OK, "{l}");
    assert_eq!(l["scene_version"], 1);
    assert_eq!(
        l["rule"]["margin"],
        json!({"unit": "degrees", "value": 1.0})
    );
    assert_eq!(l["frames"].as_array().unwrap().len(), 3600);
    // Inside up to frame 57 (x = 499); within 1° (37.9 px) up to frame 62 (x = 534).
    assert_eq!(boxes(&l), 63);
    assert_eq!(l["frames"][63], "none");
    assert!(l["frames"][117].is_null(), "a blink is missing, not none");
    assert!(l["frames"][200].is_null(), "after the recording ends");

    let rule = format!("/api/v1/studies/{study}/labelling");
    let (status, _) = api
        .put(&rule, json!({"margin": {"unit": "pixels", "value": 0.0}, "screen_width_mm": 531.0, "viewing_distance_mm": 600.0}))
        .await;
    assert_eq!(status, StatusCode::OK);
    let (_, l) = api.get(&labels).await;
    assert_eq!(boxes(&l), 58, "no margin: only the frames inside");
    assert_eq!(l["rule"]["margin"]["unit"], "pixels");
    let (status, body) = api
        .put(&rule, json!({"margin": {"unit": "degrees", "value": -2.0}}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["field"], "margin");

    assert_eq!(
        api.put(&scene, json!({"version": 1, "scene": box_at(1920)}))
            .await
            .0,
        StatusCode::OK
    );
    let (_, l) = api.get(&labels).await;
    assert_eq!(l["scene_version"], 2);
    let valid = l["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| !f.is_null())
        .count();
    assert_eq!(
        boxes(&l),
        valid,
        "every frame with gaze is on the full-frame box"
    );
    let csv = api.text(&format!("{labels}?format=csv&set=L13")).await;
    assert_eq!(csv.lines().count(), 3601);
    assert!(csv.starts_with("frame,label,x,y\n0,box,"), "{}", &csv[..40]);
    let (status, _) = api.get(&format!("{labels}?set=L7")).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
}

/// The paper's runs bridge a blink; a study may end them at gaps over some time instead,
/// and every metric answer says which rule made it.
#[tokio::test]
async fn runs_bridge_blinks_unless_the_rule_ends_them_at_long_gaps() {
    let app = spawn_app().await;
    let (api, study, participant, video) = crate::recordings::paper_setup(&app).await;
    // Ten seconds of gaze on a full-frame box, with a 150 ms blink at 3.85 s and 7.85 s.
    crate::recordings::import_example(&api, participant, video, 10.0).await;
    let full = json!({"tracks": [{"slot": "box", "keyframes": [{"frame": 0, "x": 0, "y": 0, "w": 1920, "h": 1080}]}]});
    let (status, _) = api
        .put(
            &format!("/api/v1/videos/{video}/scene"),
            json!({"version": 0, "scene": full}),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    let metrics = format!("/api/v1/studies/{study}/metrics");
    let shifts = |m: &serde_json::Value| m["rows"][0]["total_label_shifts"].as_i64().unwrap();
    let (_, paper) = api.get(&metrics).await;
    assert_eq!(shifts(&paper), 0, "one run over the blinks: {paper}");
    assert_eq!(
        paper["rule"]["split_runs_after_ms"],
        serde_json::Value::Null
    );

    let rule = format!("/api/v1/studies/{study}/labelling");
    let (status, body) = api.put(&rule, json!({"split_runs_after_ms": 100.0})).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let (_, split) = api.get(&metrics).await;
    assert_eq!(
        shifts(&split),
        2,
        "each blink (4–5 frames, over 100 ms) ends a run"
    );
    assert_eq!(split["rule"]["split_runs_after_ms"], 100.0);
    let csv = api.text(&format!("{metrics}?format=csv")).await;
    assert!(
        csv.lines().next().unwrap().ends_with(",labelling_rule"),
        "{csv}"
    );
    assert!(csv.contains("runs end at gaps over 100 ms"), "{csv}");
    let (_, longer) = {
        api.put(&rule, json!({"split_runs_after_ms": 200.0})).await;
        api.get(&metrics).await
    };
    assert_eq!(shifts(&longer), 0, "a 150 ms blink is not over 200 ms");
    let (status, body) = api.put(&rule, json!({"split_runs_after_ms": -5.0})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["field"], "split_runs_after_ms");
}

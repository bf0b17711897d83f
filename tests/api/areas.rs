//! The interest-area report on the demo's synthetic study, whose viewers' targets are
//! known: dwell times and first fixation times against the generator's truth, the CSV's
//! columns, interest periods, and the scanpath's fixations.

use gazelab::scene::Slot;
use gazelab::synth;
use reqwest::StatusCode;
use serde_json::Value;

use crate::helpers::spawn_app;

/// The truth of one recording: per slot the time the simulated viewer's target was that
/// slot with the eye tracked (ms), and the first such moment.
fn truth_of(t: &synth::Truth, slot: Slot, fps: f64) -> (f64, Option<f64>) {
    let frames: Vec<usize> = (0..t.slot.len())
        .filter(|&k| t.valid[k] && t.slot[k] == Some(slot))
        .collect();
    (
        frames.len() as f64 * 1000.0 / fps,
        frames.first().map(|&k| k as f64 * 1000.0 / fps),
    )
}

#[tokio::test]
async fn the_report_agrees_with_where_the_synthetic_viewers_looked() {
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let truth = synth::generate(&synth::fixture_settings());
    let (_, videos) = api.get(&format!("/api/v1/studies/{study}/videos")).await;
    let video = &videos.as_array().unwrap()[0];
    let (status, report) = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?video={}",
            video["id"]
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{report}");
    let fps = video["fps"].as_f64().unwrap();
    let v = usize::from(video["title"].as_str().unwrap().starts_with("Live"));
    let rows = report["rows"].as_array().unwrap();
    let (mut err_dwell, mut total_truth, mut firsts, mut late) = (0.0, 0.0, 0usize, Vec::new());
    for row in rows {
        let Some(slot) = Slot::parse(row["area"].as_str().unwrap()) else {
            continue;
        };
        let p = truth
            .participants
            .iter()
            .find(|p| p.code == row["participant"].as_str().unwrap())
            .unwrap();
        let (dwell, first) = truth_of(&p.truth[v], slot, fps);
        err_dwell += (row["dwell_ms"].as_f64().unwrap() - dwell).abs();
        total_truth += dwell;
        if let (Some(want), Some(got)) = (first, row["first_fixation_ms"].as_f64()) {
            firsts += 1;
            late.push(got - want);
        }
    }
    late.sort_by(f64::total_cmp);
    let (median, p90) = (late[late.len() / 2], late[late.len() * 9 / 10]);
    eprintln!(
        "dwell: mean abs error {:.1} % of the truth; first fixation: {firsts} compared, median {median:.0} ms, 90th {p90:.0} ms later",
        100.0 * err_dwell / total_truth
    );
    // Fixation time leaves out the saccades and blinks the truth's frames include (about a
    // tenth of the time); a first fixation starts after the saccade that reached the area.
    assert!(
        err_dwell <= 0.15 * total_truth,
        "dwell error {err_dwell} of {total_truth} ms"
    );
    assert!(firsts > 200, "{firsts}");
    assert!(
        (0.0..=60.0).contains(&median) && p90 <= 100.0,
        "first fixations {median} / {p90} ms late"
    );
    assert!(
        report["rule"]
            .as_str()
            .unwrap()
            .contains("most of its duration")
    );
    assert_eq!(report["period_words"], "the whole video");
    assert_eq!(rows.len(), 24 * 18, "24 participants × 18 areas");
    assert!(
        rows.iter().all(|r| r["detection"]["method"] == "file"),
        "the files' own fixations"
    );

    // The CSV: Data Viewer's columns, one line per participant and area.
    let csv = api
        .text(&format!(
            "/api/v1/studies/{study}/interest-areas?video={}&format=csv&method=ivt&threshold=50",
            video["id"]
        ))
        .await;
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("RECORDING_SESSION_LABEL,GROUP,VIDEO,RECORDING_ID,DETECTION,IA_LABEL,IA_DWELL_TIME,IA_DWELL_TIME_%"), "{header}");
    assert!(
        header.contains("IA_FIRST_FIXATION_TIME")
            && header.contains("IA_RUN_COUNT")
            && header.contains("IA_SKIP")
    );
    assert_eq!(lines.count(), 24 * 18);
    assert!(
        csv.contains("I-VT: samples slower than 50"),
        "the method is stated"
    );

    // An interest period: the first 10 s, then the frames where person 1 speaks.
    let first10 = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?video={}&from_s=0&to_s=10",
            video["id"]
        ))
        .await
        .1;
    let some = |r: &Value, code: &str| {
        r["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["participant"] == code && x["area"] == "elsewhere")
            .cloned()
            .unwrap()
    };
    let (whole, part) = (some(&report, "C01"), some(&first10, "C01"));
    assert!(part["visible_ms"].as_f64().unwrap() <= 10_000.0 + 1e-6);
    assert!(part["fixations"].as_u64() <= whole["fixations"].as_u64());
    let (status, speaking) = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?video={}&while=person1.speaking",
            video["id"]
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{speaking}");
    assert!(
        speaking["period_words"]
            .as_str()
            .unwrap()
            .contains("person 1 is speaking")
    );
    let (status, bad) = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?while=person9.dancing"
        ))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{bad}");
    let (status, _) = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?method=ivt&threshold=-1"
        ))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);

    // Any figure of an area compares between groups beside the metrics, Welch by default.
    let (status, compared) = api
        .post(
            &format!("/api/v1/studies/{study}/compare"),
            serde_json::json!({"a": {"group": "child", "video_id": video["id"]}, "b": {"group": "adult", "video_id": video["id"]},
                   "areas": [{"area": "person1", "column": "dwell_pct_visible"}, {"area": "box", "column": "first_fixation_ms"}]}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{compared}");
    let rows_c = compared["rows"].as_array().unwrap();
    assert_eq!(rows_c.len(), 5, "three metrics and two areas");
    let dwell = &rows_c[3];
    assert_eq!(dwell["area"]["area"], "person1");
    assert_eq!(dwell["unit"], "%");
    assert_eq!(
        dwell["a"].as_array().unwrap().len(),
        12,
        "one value per child"
    );
    assert_eq!(dwell["result"]["test"], "welch_t");
    let child_mean = dwell["groups"][0]["mean"].as_f64().unwrap();
    let reported: Vec<f64> = rows
        .iter()
        .filter(|r| r["area"] == "person1" && r["group"] == "child")
        .filter_map(|r| r["dwell_pct_visible"].as_f64())
        .collect();
    let mean = reported.iter().sum::<f64>() / reported.len() as f64;
    assert!(
        (child_mean - mean).abs() < 1e-9,
        "the report's values: {child_mean} vs {mean}"
    );
    let (status, unknown) = api
        .post(
            &format!("/api/v1/studies/{study}/compare"),
            serde_json::json!({"a": {"group": "child"}, "b": {"group": "adult"}, "areas": [{"area": "nose", "column": "fixations"}]}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{unknown}");
    let page = api
        .text(&format!(
            "/studies/{study}/compare?a_group=child&b_group=adult&area=person1&area_column=fixations"
        ))
        .await;
    assert!(
        page.contains("Fixation count: Person 1 (body and hands)"),
        "the page names it"
    );

    // The scanpath's data: fixations in order on the video's clock, inside the picture.
    let recording = whole["recording_id"].as_i64().unwrap();
    let (status, path) = api
        .get(&format!("/api/v1/recordings/{recording}/fixations"))
        .await;
    assert_eq!(status, StatusCode::OK, "{path}");
    let fixations = path["fixations"].as_array().unwrap();
    assert!(fixations.len() > 100, "{}", fixations.len());
    let onsets: Vec<f64> = fixations
        .iter()
        .map(|f| f["onset_ms"].as_f64().unwrap())
        .collect();
    assert!(onsets.windows(2).all(|w| w[0] < w[1]), "in time order");
    let width = video["width"].as_f64().unwrap();
    assert!(
        fixations
            .iter()
            .filter(|f| f["onset_ms"].as_f64().unwrap() >= 0.0)
            .all(|f| (-width..2.0 * width).contains(&f["x"].as_f64().unwrap()))
    );
}

/// In the browser: the report's page for a demo video (a row per area and group, bars as
/// long as their share), and a demo participant's scanpath over the frame on the timeline
/// page, its picture lying exactly on the video.
#[tokio::test]
async fn the_report_page_and_a_scanpath_open_in_the_browser() {
    use crate::browser::{browser_sized, chromedriver, element, log_in_as_demo_admin};
    let app = spawn_app().await;
    let (study, api) = app.demo().await;
    let (_, videos) = api.get(&format!("/api/v1/studies/{study}/videos")).await;
    let video = videos[0]["id"].as_i64().unwrap();
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser_sized(port, profile.path(), "1366,900").await;
    log_in_as_demo_admin(&c, &app).await;
    c.goto(&app.url(&format!("/studies/{study}")))
        .await
        .unwrap();
    element(&c, "#interest-areas-link")
        .await
        .click()
        .await
        .unwrap();
    element(&c, "table#areas").await;
    c.goto(&app.url(&format!("/studies/{study}/interest-areas?video={video}")))
        .await
        .unwrap();
    element(&c, "table#areas").await;
    let rows = c
        .execute(
            "return Array.from(document.querySelectorAll('#areas tbody tr')).map(r => [
               r.dataset.area, r.dataset.group,
               parseFloat(r.querySelector('svg.bar rect').getAttribute('width')),
               r.cells[3].textContent.trim()]);",
            vec![],
        )
        .await
        .unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 18 * 2, "every area for children and adults");
    for r in rows {
        let shown = r[3].as_str().unwrap();
        if let Some(pct) = shown
            .strip_suffix("\u{a0}%")
            .or_else(|| shown.split_whitespace().next())
            && let Ok(pct) = pct.trim().parse::<f64>()
        {
            assert!(
                (r[2].as_f64().unwrap() - pct.min(100.0)).abs() < 0.06,
                "{r}"
            );
        }
    }
    let href = element(&c, "#area-csv")
        .await
        .attr("href")
        .await
        .unwrap()
        .unwrap();
    assert!(
        href.contains(&format!("video={video}")) && href.contains("format=csv"),
        "{href}"
    );

    let (_, report) = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?video={video}"
        ))
        .await;
    let recording = report["rows"][0]["recording_id"].as_i64().unwrap();
    c.goto(&app.url(&format!(
        "/videos/{video}/timeline?scanpath={recording}&from_s=2&to_s=12#scanpath-panel"
    )))
    .await
    .unwrap();
    element(&c, "svg#scanpath circle").await;
    let geometry = c
        .execute(
            "const svg = document.getElementById('scanpath'), v = svg.parentElement.querySelector('video');
             const a = svg.getBoundingClientRect(), b = v.getBoundingClientRect();
             return [a.left - b.left, a.top - b.top, a.width - b.width, a.height - b.height,
                     svg.querySelectorAll('circle').length, document.getElementById('scanpath-about').textContent];",
            vec![],
        )
        .await
        .unwrap();
    for k in 0..4 {
        assert!(
            geometry[k].as_f64().unwrap().abs() <= 1.0,
            "the picture lies on the video: {geometry}"
        );
    }
    assert!(geometry[4].as_u64().unwrap() >= 5, "{geometry}");
    assert!(
        geometry[5].as_str().unwrap().contains("fixations from 2"),
        "{geometry}"
    );
    crate::browser::quit(c).await;
}

/// The import's settings choose how its recording's reports find fixations (unless a report
/// asks otherwise), are checked like a report's request, and are said on the report.
#[tokio::test]
async fn an_imports_fixation_setting_is_its_reports_default() {
    let app = spawn_app().await;
    let (api, study, _, video) = crate::recordings::paper_setup(&app).await;
    let file = crate::fixtures::fixture("eyelink/generated/synthetic_C01_12s.asc");
    let import = |settings: serde_json::Value| {
        let (api, file) = (&api, file.clone());
        async move {
            crate::recordings::import(
                api,
                file,
                "C01.asc",
                &[
                    ("participant_code", "C01".to_owned()),
                    ("video", video.to_string()),
                    ("settings", settings.to_string()),
                ],
            )
            .await
        }
    };
    let (status, refused) = import(serde_json::json!({"fixations": {"method": "ivt", "velocity_deg_s": -5.0, "min_duration_ms": 100.0}})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{refused}");
    let (status, body) = import(serde_json::json!({"fixations": {"method": "idt", "dispersion_deg": 1.5, "min_duration_ms": 100.0}})).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let (_, report) = api
        .get(&format!("/api/v1/studies/{study}/interest-areas"))
        .await;
    let detection = &report["rows"][0]["detection"];
    assert_eq!(
        (
            detection["method"].as_str(),
            detection["dispersion_deg"].as_f64()
        ),
        (Some("idt"), Some(1.5)),
        "{detection}"
    );
    let (_, asked) = api
        .get(&format!(
            "/api/v1/studies/{study}/interest-areas?method=file"
        ))
        .await;
    assert_eq!(
        asked["rows"][0]["detection"]["method"], "file",
        "the request wins"
    );
    let recording = body["recordings"][0].as_i64().unwrap();
    let page = api.text(&format!("/recordings/{recording}")).await;
    assert!(
        page.contains("I-DT: dispersion under 1.5"),
        "the setting is on the quality page"
    );
}

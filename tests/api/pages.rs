//! Every page as a first-time lab user meets it, in real Chromium at a laptop's width and at
//! a phone's: no Content Security Policy violation or script error in the console, nothing
//! wider than the screen, and the colours, shades and layouts that make a page readable.

use fantoccini::Client;
use gazelab::http::route_table;
use reqwest::Method;
use serde_json::{Value, json};

use crate::browser::{browser_sized, chromedriver, element, log_in_as_demo_admin, phone};
use crate::helpers::{Api, TestApp};

/// The browser's console since the last call (chromedriver's log endpoint; the session asks
/// for every level with `goog:loggingPrefs`).
#[derive(Debug)]
struct BrowserLog;

impl fantoccini::wd::WebDriverCompatibleCommand for BrowserLog {
    fn endpoint(
        &self,
        base_url: &url::Url,
        session_id: Option<&str>,
    ) -> Result<url::Url, url::ParseError> {
        base_url.join(&format!(
            "session/{}/se/log",
            session_id.unwrap_or_default()
        ))
    }

    fn method_and_body(&self, _: &url::Url) -> (axum::http::Method, Option<String>) {
        (
            axum::http::Method::POST,
            Some(json!({"type": "browser"}).to_string()),
        )
    }
}

/// The console's errors since the last call: CSP violations, uncaught exceptions.
async fn console_errors(c: &Client) -> Vec<String> {
    let entries = c.issue_cmd(BrowserLog).await.expect("the browser's log");
    entries
        .as_array()
        .into_iter()
        .flatten()
        .filter(|e| e["level"] == "SEVERE")
        .map(|e| e["message"].as_str().unwrap_or_default().to_owned())
        // A refused request is the page's answer, not the page's fault (the sweep opens
        // pages that answer 4xx without their query, and media the demo has none of).
        .filter(|m| !m.contains("Failed to load resource"))
        .collect()
}

/// The ids a page path names, taken from the demo study.
struct Ids {
    study: i64,
    video: i64,
    participant: i64,
    recording: i64,
    questionnaire: i64,
    slug: String,
    dataset: i64,
    job: i64,
    model: i64,
    user: i64,
}

impl Ids {
    async fn of(api: &Api, study: i64, dataset: i64, model: i64) -> Ids {
        let first = |v: Value| v[0]["id"].as_i64().expect("the demo has one");
        let q = api
            .get(&format!("/api/v1/studies/{study}/questionnaires"))
            .await
            .1;
        let m = api.get(&format!("/api/v1/models/{model}")).await.1;
        Ids {
            study,
            video: first(api.get(&format!("/api/v1/studies/{study}/videos")).await.1),
            participant: first(
                api.get(&format!("/api/v1/studies/{study}/participants"))
                    .await
                    .1,
            ),
            recording: first(
                api.get(&format!("/api/v1/studies/{study}/recordings"))
                    .await
                    .1,
            ),
            questionnaire: q[0]["id"].as_i64().unwrap(),
            slug: q[0]["slug"].as_str().unwrap().to_owned(),
            dataset,
            job: m["job_id"].as_i64().expect("a trained model names its job"),
            model,
            user: api.get("/api/v1/me").await.1["id"].as_i64().unwrap(),
        }
    }

    /// Every page of the route table a browser opens (downloads and media left out), with
    /// its ids filled in.
    fn pages(&self) -> Vec<String> {
        let mut pages: Vec<String> = route_table()
            .into_iter()
            .filter(|(method, path)| {
                *method == Method::GET
                    && !path.starts_with("/api/")
                    && path != "/healthz"
                    && !path.ends_with(".csv")
                    && !path.ends_with("/video")
                    && !path.ends_with("/cvat")
            })
            .map(|(_, path)| {
                path.replace("{study_id}", &self.study.to_string())
                    .replace("{video_id}", &self.video.to_string())
                    .replace("{participant_id}", &self.participant.to_string())
                    .replace("{recording_id}", &self.recording.to_string())
                    .replace("{questionnaire_id}", &self.questionnaire.to_string())
                    .replace("{slug}", &self.slug)
                    .replace("{dataset_id}", &self.dataset.to_string())
                    .replace("{job_id}", &self.job.to_string())
                    .replace("{model_id}", &self.model.to_string())
                    .replace("{user_id}", &self.user.to_string())
                    .replace("{version}", "1")
            })
            .collect();
        for path in &pages {
            assert!(!path.contains('{'), "the sweep cannot fill in {path}");
        }
        // Pages whose content needs a query: the replay of a video, a comparison.
        pages.push(format!(
            "/models/{}/replay?video={}",
            self.model, self.video
        ));
        pages.push(format!(
            "/studies/{}/models/compare?model={}&other={}",
            self.study, self.model, self.model
        ));
        pages.sort();
        pages
    }
}

/// The demo with a model trained on its first dataset, and a browser logged in as its admin
/// at `size` ("width,height").
async fn demo_in_browser() -> (TestApp, Api, Ids) {
    let (app, api, study, dataset) = crate::jobs::demo(1).await;
    let model = crate::models::trained(&api, study, dataset, crate::jobs::small(1, 40)).await;
    let ids = Ids::of(&api, study, dataset, model).await;
    (app, api, ids)
}

async fn open(c: &Client, app: &TestApp, path: &str) {
    c.goto(&app.url(path)).await.unwrap();
    // Scripts that lay the page out run on load.
    c.execute_async(
        "const done = arguments[arguments.length - 1];
         if (document.readyState === 'complete') setTimeout(done, 50);
         else addEventListener('load', () => setTimeout(done, 50));",
        vec![],
    )
    .await
    .unwrap();
}

#[tokio::test]
async fn every_page_keeps_the_content_security_policy_and_fits_a_phone() {
    let (app, _api, ids) = demo_in_browser().await;
    let (_driver, port) = chromedriver().await;
    let pages = ids.pages();
    assert!(pages.len() > 25, "{pages:?}");
    let mut all = Vec::new();
    for (size, width) in [("1366,900", 1366), ("390,844", 390)] {
        let profile = tempfile::tempdir().unwrap();
        let c = if width < 500 {
            phone(port, profile.path()).await
        } else {
            browser_sized(port, profile.path(), size).await
        };
        log_in_as_demo_admin(&c, &app).await;
        // The console is read at all: an error a page logs is seen.
        c.execute("console.error('gazelab console check')", vec![])
            .await
            .unwrap();
        let seen = console_errors(&c).await;
        assert!(
            seen.iter().any(|m| m.contains("gazelab console check")),
            "{seen:?}"
        );
        let mut problems = Vec::new();
        for path in &pages {
            open(&c, &app, path).await;
            for error in console_errors(&c).await {
                problems.push(format!("{path} at {width} px: {error}"));
            }
            let widths = c
                .execute(
                    "const root = document.documentElement, viewport = root.clientWidth;
                     // The outermost elements that stick out, to say what to fix.
                     const clipped = (e) => {
                       for (let a = e.parentElement; a; a = a.parentElement)
                         if (getComputedStyle(a).overflowX !== 'visible') return true;
                       return false;
                     };
                     const out = Array.from(document.querySelectorAll('body *'))
                       .filter(e => e.getBoundingClientRect().right > viewport + 1 && !clipped(e)
                                    && !(e.parentElement && e.parentElement.getBoundingClientRect().right > viewport + 1))
                       .slice(0, 4)
                       .map(e => e.tagName.toLowerCase() + (e.id ? '#' + e.id : '') + (e.className && e.className.baseVal === undefined ? '.' + e.className.split(' ').join('.') : '')
                                 + ' ' + Math.round(e.getBoundingClientRect().right));
                     return [root.scrollWidth, viewport, out];",
                    vec![],
                )
                .await
                .unwrap();
            // No label of a plot is cut by the edge of its picture.
            let cut = c
                .execute(
                    "const out = [];
                     for (const svg of document.querySelectorAll('svg')) {
                       const box = svg.getBoundingClientRect();
                       if (box.width === 0) continue;
                       for (const t of svg.querySelectorAll('text')) {
                         const r = t.getBoundingClientRect();
                         if (r.width === 0 || !t.textContent.trim()) continue;
                         if (r.left < box.left - 1 || r.right > box.right + 1 || r.top < box.top - 1 || r.bottom > box.bottom + 1)
                           out.push((svg.id || svg.className.baseVal) + ': ' + t.textContent.trim());
                       }
                     }
                     return out.slice(0, 5);",
                    vec![],
                )
                .await
                .unwrap();
            if cut.as_array().is_some_and(|c| !c.is_empty()) {
                problems.push(format!("{path} at {width} px cuts plot labels: {cut}"));
            }
            // A number and its "%" never part at a line's end: a no-break space between.
            let parted = c
                .execute(
                    "return document.body ? (document.body.innerText.match(/[0-9] %/g) || []).length : 0;",
                    vec![],
                )
                .await
                .unwrap();
            if parted != 0 {
                problems.push(format!(
                    "{path} at {width} px: {parted} percentages with a breaking space before the %"
                ));
            }
            let (scroll, viewport) = (widths[0].as_i64().unwrap(), widths[1].as_i64().unwrap());
            if scroll > viewport {
                problems.push(format!(
                    "{path} at {width} px is {scroll} px wide in a {viewport} px viewport: {}",
                    widths[2]
                ));
            }
        }
        all.extend(problems);
        crate::browser::quit(c).await;
    }
    assert!(all.is_empty(), "{all:#?}");
}

/// The colours and shades that carry meaning come from the stylesheet (the CSP allows no
/// inline style), and a form's checkboxes sit beside their words.
#[tokio::test]
async fn colours_shades_and_checkboxes_read_as_meant() {
    let (app, _api, ids) = demo_in_browser().await;
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser_sized(port, profile.path(), "1366,900").await;
    log_in_as_demo_admin(&c, &app).await;

    // The Likert legend: five swatches, each the colour of its answer's bars.
    open(&c, &app, &format!("/questionnaires/{}", ids.questionnaire)).await;
    element(&c, "svg.likert-chart rect").await;
    let legend = c
        .execute(
            "return [1,2,3,4,5].map(k => {
               const swatch = document.querySelector('.legend .a' + k);
               const bar = document.querySelector('svg.likert-chart rect.a' + k);
               return [getComputedStyle(swatch).color, bar ? getComputedStyle(bar).fill : null];
             });",
            vec![],
        )
        .await
        .unwrap();
    let swatches: Vec<&str> = (0..5).map(|k| legend[k][0].as_str().unwrap()).collect();
    let mut distinct = swatches.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 5, "five colours: {legend}");
    assert!(
        !swatches.contains(&"rgb(0, 0, 0)"),
        "no black swatch: {legend}"
    );
    for k in 0..5 {
        if let Some(fill) = legend[k][1].as_str() {
            assert_eq!(
                fill,
                swatches[k],
                "answer {}'s bar and swatch: {legend}",
                k + 1
            );
        }
    }

    // The public link is the whole address, with a button that copies it.
    let link = c
        .execute(
            "return [document.getElementById('public-link').textContent,
                     document.querySelector('button[data-copy=public-link]').hidden];",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        link[0],
        json!(app.url(&format!("/q/{}", ids.slug))),
        "the whole address: {link}"
    );
    assert_eq!(link[1], false, "the copy button shows: {link}");

    // Plots say their units: a time axis under the timeline, a colour scale under the
    // heatmap, the value's unit beside a comparison's boxes, seconds beside frame counts.
    open(&c, &app, &format!("/videos/{}/timeline", ids.video)).await;
    let ticks = c
        .execute(
            "return Array.from(document.querySelectorAll('#time-axis text')).map(t => t.textContent);",
            vec![],
        )
        .await
        .unwrap();
    let ticks = ticks.as_array().unwrap();
    assert!(ticks.len() >= 3, "{ticks:?}");
    assert!(
        ticks.last().unwrap().as_str().unwrap().ends_with(" s"),
        "{ticks:?}"
    );
    open(&c, &app, &format!("/recordings/{}", ids.recording)).await;
    let scale = c
        .execute(
            "return Array.from(document.querySelectorAll('#heat-scale text')).map(t => t.textContent);",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(scale.as_array().unwrap().len(), 6, "{scale}");
    assert!(
        scale[0].as_str().unwrap().contains("frames (seconds)"),
        "{scale}"
    );
    assert!(scale[5].as_str().unwrap().ends_with(" s)"), "{scale}");
    open(&c, &app, &format!("/studies/{}/compare", ids.study)).await;
    let units = c
        .execute(
            "return Array.from(document.querySelectorAll('svg.boxplot .unit')).map(t => t.textContent);",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        units,
        json!(["video frames", "label changes", "video frames"]),
        "one unit per metric"
    );
    open(&c, &app, &format!("/studies/{}/metrics", ids.study)).await;
    let first = element(&c, "#metrics tbody td.num")
        .await
        .text()
        .await
        .unwrap();
    assert!(first.contains(" s)"), "frames with seconds: {first}");

    // The confusion matrix is shaded by each cell's share of its row.
    open(&c, &app, &format!("/models/{}", ids.model)).await;
    element(&c, "table.matrix td").await;
    let shades = c
        .execute(
            "return Array.from(document.querySelectorAll('table.matrix td'))
               .map(td => getComputedStyle(td).backgroundColor);",
            vec![],
        )
        .await
        .unwrap();
    let shades: Vec<&str> = shades
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(
        shades
            .iter()
            .any(|s| s.starts_with("rgba(31, 119, 180, 0.") || *s == "rgb(31, 119, 180)"),
        "some cell is shaded: {shades:?}"
    );
    let mut levels = shades.clone();
    levels.sort();
    levels.dedup();
    assert!(levels.len() > 1, "cells differ in shade: {shades:?}");

    // Checkboxes: the box on the line of its words, before them.
    open(&c, &app, &format!("/studies/{}/datasets", ids.study)).await;
    let placed = c
        .execute(
            "return Array.from(document.querySelectorAll('label > input[type=checkbox]')).map(box => {
               const b = box.getBoundingClientRect();
               const range = document.createRange();
               range.selectNodeContents(box.parentElement);
               const words = Array.from(range.getClientRects()).filter(r => r.left >= b.right - 1);
               const w = words.length ? words[0] : null;
               return {box_left: b.left, box_mid: (b.top + b.bottom) / 2,
                       words_left: w ? w.left : null, words_top: w ? w.top : null, words_bottom: w ? w.bottom : null};
             });",
            vec![],
        )
        .await
        .unwrap();
    let placed = placed.as_array().unwrap();
    assert!(placed.len() >= 2, "{placed:?}");
    for p in placed {
        let left = p["words_left"].as_f64().expect("words right of the box");
        assert!(left > p["box_left"].as_f64().unwrap(), "{p}");
        let mid = p["box_mid"].as_f64().unwrap();
        assert!(
            (p["words_top"].as_f64().unwrap()..=p["words_bottom"].as_f64().unwrap()).contains(&mid),
            "the box sits on its words' line: {p}"
        );
    }
    crate::browser::quit(c).await;
}

/// Forms and tables say what they hold: the new-questionnaire form starts empty with an
/// example, a published questionnaire's fixed fields look disabled, its QR code shows, the
/// model page warns exactly when the model is below the lookup baseline, and the tokens
/// page dates each token's creation and last use.
#[tokio::test]
async fn forms_warnings_and_dates_say_what_they_hold() {
    let (app, api, ids) = demo_in_browser().await;
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser_sized(port, profile.path(), "1366,900").await;
    log_in_as_demo_admin(&c, &app).await;

    open(&c, &app, &format!("/studies/{}/questionnaires", ids.study)).await;
    let title = c
        .execute(
            "const t = document.getElementById('title'); return [t.value, t.placeholder];",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(title[0], "", "not another questionnaire's title: {title}");
    assert!(title[1].as_str().unwrap().starts_with("e.g."), "{title}");

    open(&c, &app, &format!("/questionnaires/{}", ids.questionnaire)).await;
    let looks = c
        .execute(
            "const fixed = document.querySelector('fieldset:disabled #title');
             const open = document.getElementById('count');
             const qr = document.getElementById('qr');
             return [getComputedStyle(fixed).backgroundColor, getComputedStyle(open).backgroundColor,
                     getComputedStyle(fixed).borderTopStyle, qr.complete && qr.naturalWidth > 0];",
            vec![],
        )
        .await
        .unwrap();
    assert_ne!(looks[0], looks[1], "a fixed field is shaded: {looks}");
    assert_eq!(looks[2], "dashed", "{looks}");
    assert_eq!(looks[3], true, "the QR code loads: {looks}");

    let (_, model) = api.get(&format!("/api/v1/models/{}", ids.model)).await;
    let cv = &model["result"]["cv"];
    let below = cv["top_mean"][0].as_f64().unwrap() < cv["baseline_mean"].as_f64().unwrap();
    open(&c, &app, &format!("/models/{}", ids.model)).await;
    element(&c, "table.matrix").await;
    let warned = c
        .execute(
            "const w = document.getElementById('below-baseline'); return w ? w.textContent : null;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(warned.is_string(), below, "{warned} for {cv}");
    if let Some(text) = warned.as_str() {
        assert!(text.contains("worse than the lookup baseline"), "{text}");
    }

    open(&c, &app, "/tokens").await;
    let dates = c
        .execute(
            "return Array.from(document.querySelectorAll('table tbody tr'))
               .map(r => [r.querySelector('.created').textContent, r.querySelector('.used').textContent]);",
            vec![],
        )
        .await
        .unwrap();
    let dates = dates.as_array().unwrap();
    assert!(!dates.is_empty());
    let year = time::OffsetDateTime::now_utc().year().to_string();
    for d in dates {
        assert!(d[0].as_str().unwrap().contains(&year), "created: {d}");
    }
    assert!(
        dates.iter().any(|d| d[1].as_str().unwrap().contains(&year)),
        "the token this test calls the API with has been used: {dates:?}"
    );
    crate::browser::quit(c).await;
}

/// The annotator's buttons stay where they are while the frame number grows.
#[tokio::test]
async fn the_annotators_toolbar_stays_put_as_the_frame_number_grows() {
    let (app, api, ids) = demo_in_browser().await;
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser_sized(port, profile.path(), "1366,900").await;
    log_in_as_demo_admin(&c, &app).await;
    open(&c, &app, &format!("/videos/{}/annotate", ids.video)).await;
    element(&c, "#save-status[data-state='saved']").await;
    // Steps forward with the arrow keys (shift: ten frames) until `frame` is shown.
    let play_at = |frame: u32| {
        let c = c.clone();
        async move {
            c.execute(
                "const target = arguments[0];
                 const key = (shift) => document.getElementById('overlay').dispatchEvent(
                   new KeyboardEvent('keydown', {key: 'ArrowRight', shiftKey: shift, bubbles: true}));
                 let now = parseInt(document.getElementById('frame-no').textContent, 10);
                 while (now + 10 <= target) { key(true); now += 10; }
                 while (now < target) { key(false); now += 1; }",
                vec![json!(frame)],
            )
            .await
            .unwrap();
            element(&c, &format!("#overlay[data-shown='{frame}']")).await;
            c.execute(
                "return {x: document.getElementById('play').getBoundingClientRect().left,
                         shown: document.getElementById('frame-no').textContent};",
                vec![],
            )
            .await
            .unwrap()
        }
    };
    // What the drawing's solid and dashed boxes and the timeline's colours mean is said.
    let legend = element(&c, "#annotator-legend").await.text().await.unwrap();
    assert!(
        legend.contains("dashed") && legend.contains("grey"),
        "{legend}"
    );
    let first = play_at(3).await;
    let later = play_at(1050).await;
    assert_eq!(first["shown"], "3", "{first}");
    assert_eq!(later["shown"], "1050", "{later}");
    assert_eq!(first["x"], later["x"], "Play did not move: {first} {later}");

    // Backspace takes a keyframe away only from the drawing area: the first keyframe
    // after frame 1050 of some track, reached with the arrows, survives a Backspace meant
    // for the page and goes with one on the canvas.
    let scene = api
        .get(&format!("/api/v1/videos/{}/scene", ids.video))
        .await
        .1;
    let (slot, frame) = scene["scene"]["tracks"]
        .as_array()
        .unwrap()
        .iter()
        .find_map(|t| {
            let k = t["keyframes"]
                .as_array()?
                .iter()
                .map(|k| k["frame"].as_u64().unwrap())
                .find(|f| *f > 1050)?;
            Some((t["slot"].as_str()?.to_owned(), k as u32))
        })
        .expect("a keyframe after frame 1050");
    c.execute(
        "document.querySelector(`#track-list button[data-slot='${arguments[0]}']`).click();",
        vec![json!(slot)],
    )
    .await
    .unwrap();
    play_at(frame).await;
    let count = |c: Client, slot: String| async move {
        c.execute(
            "return document.querySelector(`#track-list button[data-slot='${arguments[0]}'] .count`).textContent;",
            vec![json!(slot)],
        )
        .await
        .unwrap()
    };
    let before = count(c.clone(), slot.clone()).await;
    let press = |target: &'static str| {
        let c = c.clone();
        async move {
            c.execute(
                &format!("{target}.dispatchEvent(new KeyboardEvent('keydown', {{key: 'Backspace', bubbles: true}}));"),
                vec![],
            )
            .await
            .unwrap();
        }
    };
    press("document.body").await;
    assert_eq!(
        count(c.clone(), slot.clone()).await,
        before,
        "a stray Backspace keeps the keyframe"
    );
    press("document.getElementById('overlay')").await;
    let after = count(c.clone(), slot.clone()).await;
    assert_eq!(
        after.as_str().unwrap().parse::<u32>().unwrap() + 1,
        before.as_str().unwrap().parse::<u32>().unwrap(),
        "Backspace on the drawing area deletes it"
    );
    crate::browser::quit(c).await;
}

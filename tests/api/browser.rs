//! Real Chromium through chromedriver: a newcomer's first session in the browser.

use std::process::Stdio;
use std::time::Duration;

use fantoccini::{Client, ClientBuilder, Locator};
use gazelab::account::Role;
use serde_json::{Value, json};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

use crate::helpers::{FIXTURE_VIDEO, PASSWORD, spawn_app};

const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const CHROMIUM: &str = "/usr/bin/chromium";

/// Ends the WebDriver session. Its answer is Chromium's shutdown, not gazelab's behaviour:
/// under a loaded CI machine the DELETE has failed once after every assertion of a test held,
/// so a failure is reported on stderr (for whoever reads the log) and does not fail the test.
/// chromedriver and the profile folder go with their guards either way.
pub(crate) async fn quit(c: Client) {
    if let Err(e) = c.close().await {
        eprintln!("closing the Chromium session failed (ignored): {e:?}");
    }
}

/// A running chromedriver and the Chromium it starts, in a process group of their own:
/// dropping it kills the whole group. Killing chromedriver alone left its Chromium running
/// after the test (a test that panics never ends its session).
pub(crate) struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        if let Some(group) = self.0.id() {
            // SAFETY: kill only sends a signal, to the group chromedriver leads.
            unsafe { libc::kill(-(group as libc::pid_t), libc::SIGKILL) };
        }
    }
}

/// chromedriver on a free port, ready once it says so on stdout.
pub(crate) async fn chromedriver() -> (Driver, u16) {
    assert!(
        std::path::Path::new(CHROMEDRIVER).exists() && std::path::Path::new(CHROMIUM).exists(),
        "browser tests need Debian's chromium and chromium-driver: run scripts/test.sh, which installs them"
    );
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut child = Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .stdout(Stdio::piped())
        .process_group(0)
        .kill_on_drop(true)
        .spawn()
        .expect("chromedriver starts");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    while let Some(line) = lines.next_line().await.unwrap() {
        if line.contains("started successfully") {
            tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
            return (Driver(child), port);
        }
    }
    panic!("chromedriver exited before it was ready");
}

async fn browser(port: u16, profile: &std::path::Path) -> Client {
    browser_sized(port, profile, "1280,900").await
}

/// A phone: Chromium's device emulation at 390 × 844 CSS pixels (a headless window cannot
/// be made narrower than 500 pixels).
pub(crate) async fn phone(port: u16, profile: &std::path::Path) -> Client {
    session(
        port,
        profile,
        "500,900",
        Some(json!({"deviceMetrics": {"width": 390, "height": 844, "pixelRatio": 1.0, "mobile": true, "touch": true}})),
    )
    .await
}

pub(crate) async fn browser_sized(port: u16, profile: &std::path::Path, size: &str) -> Client {
    session(port, profile, size, None).await
}

async fn session(
    port: u16,
    profile: &std::path::Path,
    size: &str,
    emulation: Option<Value>,
) -> Client {
    let args = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--autoplay-policy=no-user-gesture-required",
    ];
    let mut args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    args.push(format!("--user-data-dir={}", profile.display()));
    args.push(format!("--window-size={size}"));
    let mut caps = serde_json::Map::new();
    let mut options = json!({ "binary": CHROMIUM, "args": args });
    if let Some(emulation) = emulation {
        options["mobileEmulation"] = emulation;
    }
    caps.insert("goog:chromeOptions".into(), options);
    // The console, for the tests that read it (CSP violations, script errors).
    caps.insert("goog:loggingPrefs".into(), json!({ "browser": "ALL" }));
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .expect("a Chromium session")
}

/// Waits for an element, as a user waits for the next page. Pick selectors that exist only
/// on the page being waited for, so an element of the page being left is never taken.
pub(crate) async fn element(c: &Client, css: &str) -> fantoccini::elements::Element {
    c.wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css} did not appear: {e}"))
}

async fn fill(c: &Client, css: &str, text: &str) {
    element(c, css).await.send_keys(text).await.unwrap();
}

async fn click(c: &Client, css: &str) {
    element(c, css).await.click().await.unwrap();
}

/// Logs in through the form as the demo's admin, as a newcomer to the demo does.
pub(crate) async fn log_in_as_demo_admin(c: &Client, app: &crate::helpers::TestApp) {
    log_in(
        c,
        &app.base,
        gazelab::demo::DEMO_EMAIL,
        gazelab::demo::DEMO_PASSWORD,
    )
    .await;
}

/// Logs in through the form of the server at `base`.
async fn log_in(c: &Client, base: &str, email: &str, password: &str) {
    c.goto(&format!("{base}/login")).await.unwrap();
    fill(c, "#email", email).await;
    fill(c, "#password", password).await;
    click(c, "form[action='/login'] button").await;
    element(c, "header .who").await;
}

/// Marks the page shown, for [`left`] to tell it from the next one.
async fn mark_page(c: &Client) {
    c.execute("document.documentElement.dataset.leaving = 'true';", vec![])
        .await
        .unwrap();
}

/// Waits until the page marked by [`mark_page`] is gone: for a next page that has the same
/// selectors as the one left (Back to an earlier page of statements, a reload), where
/// waiting for an element could take the old page's.
async fn left(c: &Client, after: &str) {
    c.wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::Css("html:not([data-leaving])"))
        .await
        .unwrap_or_else(|e| panic!("the page stayed after {after}: {e}"));
}

/// Clicks `css`, which leaves the page, and waits until the page it was on is gone.
async fn click_away(c: &Client, css: &str) {
    mark_page(c).await;
    click(c, css).await;
    left(c, css).await;
}

/// Reloads the page and waits until the new one is there.
async fn reload(c: &Client) {
    mark_page(c).await;
    c.refresh().await.unwrap();
    left(c, "the reload").await;
}

async fn text_of(c: &Client, css: &str) -> String {
    element(c, css).await.text().await.unwrap()
}

#[tokio::test]
async fn an_experimenter_logs_in_adds_a_participant_and_uploads_a_video_that_plays() {
    let app = spawn_app().await;
    app.add_user("ada@lab.example", Role::Experimenter).await;
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;

    c.goto(&app.url("/")).await.unwrap();
    assert!(
        c.current_url().await.unwrap().path().starts_with("/login"),
        "a visitor is sent to the login form"
    );
    fill(&c, "#email", "ada@lab.example").await;
    fill(&c, "#password", PASSWORD).await;
    click(&c, "form[action='/login'] button").await;
    assert!(text_of(&c, "header .who").await.contains("ada@lab.example"));

    click(&c, "a[href='/studies/new']").await;
    fill(&c, "#name", "Nao gaze study").await;
    click(&c, "main form button[type=submit]").await;
    element(&c, "#videos").await;
    assert_eq!(text_of(&c, "main h1").await, "Nao gaze study");

    click(&c, "#participants a.button").await;
    fill(&c, "#code", "C01").await;
    fill(&c, "#age_years", "8").await;
    click(&c, "input[name=group][value=child]").await;
    click(&c, "main form button[type=submit]").await;
    assert!(
        text_of(&c, ".flash")
            .await
            .contains("Participant C01 added.")
    );
    assert!(text_of(&c, "#participants table").await.contains("C01"));

    click(&c, "#videos a.button").await;
    element(&c, "#file")
        .await
        .send_keys(FIXTURE_VIDEO)
        .await
        .unwrap();
    click(&c, "#submit").await;
    // The upload page's script sends the file and then opens the video's page.
    c.wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::Css("video#player"))
        .await
        .unwrap();
    assert!(text_of(&c, "dl.facts").await.contains("320 × 180 px"));

    let played: Value = c
        .execute_async(
            r#"const done = arguments[arguments.length - 1];
               const v = document.getElementById('player');
               v.muted = true;
               v.play().then(() => {
                 const t0 = performance.now();
                 const check = () => {
                   if (v.currentTime > 0.3) done({ok: true, width: v.videoWidth, t: v.currentTime});
                   else if (performance.now() - t0 > 15000) done({ok: false, error: v.error && v.error.code, t: v.currentTime});
                   else setTimeout(check, 50);
                 };
                 check();
               }).catch((e) => done({ok: false, error: String(e)}));"#,
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        played["ok"], true,
        "the video plays in the browser: {played}"
    );
    assert_eq!(played["width"], 320);
    quit(c).await;
}

#[tokio::test]
async fn an_experimenter_imports_eyelink_files_and_reads_the_quality_page() {
    let app = spawn_app().await;
    gazelab::demo::seed(&app.store).await.unwrap();
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    let files = tempfile::tempdir().unwrap();
    // As long as the demo's first video, with a 150 ms blink every 4 s.
    let asc = String::from_utf8(gazelab::eyelink::writer::write_asc(
        &gazelab::eyelink::writer::example_session(120.0, 1000.0, 30.0),
    ))
    .unwrap();
    let path = files.path().join("A03.asc");
    std::fs::write(
        &path,
        asc.replace("VIDEO_START example", "VIDEO_START browser"),
    )
    .unwrap();

    log_in_as_demo_admin(&c, &app).await;
    c.goto(&app.url("/studies/1/recordings/new")).await.unwrap();
    fill(&c, "#files", &path.display().to_string()).await;
    // The row guesses the participant from the file name and imports at once.
    let row = element(&c, "#queue li.done").await;
    let text = row.text().await.unwrap();
    assert!(
        text.contains("A03.asc") && text.contains("Imported"),
        "{text}"
    );
    click(&c, "#queue li.done .status a").await;
    element(&c, "svg.timeplot").await;
    assert!(text_of(&c, "main h1").await.starts_with("A03 watching"));
    let gaps = c
        .find_all(Locator::Css("svg.timeplot rect.gap"))
        .await
        .unwrap()
        .len();
    assert_eq!(gaps, 30, "one gap for each of the 30 blinks");
    quit(c).await;
}

#[tokio::test]
async fn a_respondent_completes_the_questionnaire_on_a_phone_sized_screen() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let fields = json!({"title": "Robot gaze", "statements": ["The robot looked at the right person.", "The robot seemed attentive."]});
    let id = two_video_draft(&api, study, ["children model", "adult model"], fields).await;
    let slug = publish(&api, id).await;

    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = phone(port, profile.path()).await;
    c.goto(&app.url(&format!("/q/{slug}"))).await.unwrap();
    let width: Value = c
        .execute(
            "return document.documentElement.scrollWidth <= window.innerWidth + 1;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(width, true, "nothing wider than a phone screen");
    click(&c, "form[action$='/start'] button").await;
    fill(&c, "#age", "27").await;
    click(&c, "input[name=gender][value=female]").await;
    click(&c, "form[action$='/demographics'] button").await;
    for round in 0..2 {
        element(&c, "video#stimulus").await;
        let disabled = element(&c, "#continue")
            .await
            .attr("disabled")
            .await
            .unwrap();
        assert!(
            disabled.is_some(),
            "the statements are locked until the video has played"
        );
        c.execute(
            "const v = document.getElementById('stimulus'); v.muted = true; v.play();",
            vec![],
        )
        .await
        .unwrap();
        // The button unlocks when the video ends (2 s).
        c.wait()
            .at_most(Duration::from_secs(20))
            .for_element(Locator::Css("#continue:not([disabled])"))
            .await
            .unwrap();
        click(&c, "#continue").await;
        element(&c, "form#answers").await;
        let legends = c.find_all(Locator::Css("fieldset.likert")).await.unwrap();
        assert_eq!(legends.len(), 2);
        // By keyboard: focus the first option of each statement, move to "Agree" with arrows.
        for fieldset in legends {
            let first = fieldset
                .find(Locator::Css("input[type=radio]"))
                .await
                .unwrap();
            first.click().await.unwrap();
            first.send_keys("\u{E014}\u{E014}\u{E014}").await.unwrap();
        }
        // The last page's button submits; the earlier ones continue.
        let button = text_of(&c, "#answers-done").await;
        assert_eq!(button, if round == 1 { "Submit" } else { "Continue" });
        click(&c, "#answers-done").await;
        if round == 0 {
            element(&c, "video#stimulus").await;
            assert!(text_of(&c, ".steps span").await.contains("Step 4 of 6"));
        }
    }
    assert!(
        text_of(&c, "section[role=status] h2")
            .await
            .contains("Thank you")
    );
    let values: Vec<i64> = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT value FROM answers"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    assert_eq!(
        values,
        vec![4, 4, 4, 4],
        "arrow keys moved each answer from 1 to 4"
    );
    quit(c).await;
}

/// The timeline: one row per participant of the demo, children and adults apart; the
/// cursor follows the playing video and a clicked row's gaze dot sits on that participant's
/// gaze of the frame shown.
#[tokio::test]
async fn the_timeline_shows_everyone_and_a_chosen_participants_gaze_over_the_video() {
    let app = spawn_app().await;
    gazelab::demo::seed(&app.store).await.unwrap();
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in_as_demo_admin(&c, &app).await;
    c.goto(&app.url("/videos/1/timeline")).await.unwrap();
    element(&c, "#timeline").await;
    let rows = c.find_all(Locator::Css("#timeline .row")).await.unwrap();
    assert_eq!(rows.len(), 24);
    let groups: Vec<String> = {
        let mut out = Vec::new();
        for g in c
            .find_all(Locator::Css("#timeline text.group"))
            .await
            .unwrap()
        {
            out.push(g.text().await.unwrap());
        }
        out
    };
    assert_eq!(groups, ["Children", "Adults"]);

    click(&c, "#timeline .row[data-code='A05']").await;
    element(&c, "#stage[data-showing='A05']").await;
    // Seek to 10 s: frame 300; the dot must be A05's gaze there.
    let shown: Value = c
        .execute_async(
            r#"const done = arguments[arguments.length - 1];
               const v = document.getElementById('stimulus');
               const canvas = document.getElementById('gaze');
               v.addEventListener('seeked', () => setTimeout(() => done({frame: canvas.dataset.frame, dot: canvas.dataset.dot}), 50), {once: true});
               v.currentTime = 10.01;"#,
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(shown["frame"], "300", "{shown}");
    let a05 = gazelab::store::recordings::list(&app.store.db, gazelab::ids::StudyId(1))
        .await
        .unwrap()
        .into_iter()
        .find(|r| r.participant_code == "A05" && r.video_id == gazelab::ids::VideoId(1))
        .unwrap();
    let frames = gazelab::store::recordings::frames(&app.store.db, a05.id)
        .await
        .unwrap();
    let expected = match (frames[300].x, frames[300].y) {
        (Some(x), Some(y)) => format!("{x:.1},{y:.1}"),
        _ => "none".into(),
    };
    assert_eq!(shown["dot"], expected.as_str());

    the_cursor_follows_the_video(&c).await;
    quit(c).await;
}

/// Plays the stage's video for a moment: the timeline's cursor must move with it.
async fn the_cursor_follows_the_video(c: &Client) {
    let moved: Value = c
        .execute_async(
            r#"const done = arguments[arguments.length - 1];
               const v = document.getElementById('stimulus');
               const cursor = document.getElementById('cursor');
               const before = parseFloat(cursor.getAttribute('x1'));
               v.play().then(() => setTimeout(() => { v.pause(); done({before, after: parseFloat(cursor.getAttribute('x1'))}); }, 800))
                 .catch((e) => done({error: String(e)}));"#,
            vec![],
        )
        .await
        .unwrap();
    assert!(
        moved["after"].as_f64().unwrap() > moved["before"].as_f64().unwrap(),
        "the cursor follows the video: {moved}"
    );
}

/// Reads the frame number the synthetic video burns into its top-left corner (a 3×5 pixel
/// font, 16 reference pixels a cell), from the picture the browser shows.
const READ_COUNTER: &str = r#"
    const v = document.getElementById('video');
    const c = document.createElement('canvas');
    c.width = v.videoWidth; c.height = v.videoHeight;
    const g = c.getContext('2d');
    g.drawImage(v, 0, 0);
    const s = v.videoWidth / 1920;
    const glyphs = [[7,5,5,5,7],[2,6,2,2,7],[7,1,7,4,7],[7,1,7,1,7],[5,5,7,1,1],[7,4,7,1,7],[7,4,7,5,7],[7,1,2,2,2],[7,5,7,5,7],[7,5,7,1,7]];
    let n = 0;
    for (let i = 0; i < 4; i++) {
      const rows = [];
      for (let r = 0; r < 5; r++) {
        let bits = 0;
        for (let col = 0; col < 3; col++) {
          const x = Math.round((32 + (i * 4 + col) * 16 + 8) * s), y = Math.round((32 + r * 16 + 8) * s);
          const p = g.getImageData(x, y, 1, 1).data;
          if (p[0] + p[1] + p[2] > 384) bits |= 4 >> col;
        }
        rows.push(bits);
      }
      const d = glyphs.findIndex((gl) => gl.every((b, r) => b === rows[r]));
      if (d < 0) return -1;
      n = n * 10 + d;
    }
    return n;"#;

/// What the annotator shows: its frame number, the frame the picture has settled on, and
/// the number burned into that picture.
async fn shown_frame(c: &Client, expected: u32) -> (String, i64) {
    element(c, &format!("#overlay[data-shown='{expected}']")).await;
    let number = text_of(c, "#frame-no").await;
    let picture = c.execute(READ_COUNTER, vec![]).await.unwrap();
    (number, picture.as_i64().unwrap())
}

async fn keys(c: &Client, keys: &[char]) {
    let text: String = keys.iter().collect();
    element(c, "#overlay").await.send_keys(&text).await.unwrap();
}

/// What keeps a browser session alive: chromedriver and the profile folder.
type Session = (Driver, tempfile::TempDir);

/// The annotator ann@lab.example, a member of `study`, in Chromium on the annotator page of
/// the synthetic animation, uploaded into `study` for her.
async fn annotator_on_an_animation(
    app: &crate::helpers::TestApp,
    api: &crate::helpers::Api,
    study: i64,
) -> (Session, Client, i64) {
    let video = animation_in(api, study).await["id"].as_i64().unwrap();
    let (session, c) = annotator_as_ann(app, api, study, video).await;
    (session, c, video)
}

/// ann@lab.example made a member of `study` and, in Chromium, on the annotator page of
/// `video`.
async fn annotator_as_ann(
    app: &crate::helpers::TestApp,
    api: &crate::helpers::Api,
    study: i64,
    video: i64,
) -> (Session, Client) {
    app.member(api, study, "ann@lab.example", Role::Annotator)
        .await;
    let (driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in(&c, &app.base, "ann@lab.example", PASSWORD).await;
    c.goto(&app.url(&format!("/videos/{video}/annotate")))
        .await
        .unwrap();
    ((driver, profile), c)
}

/// The synthetic animation (640 × 360) uploaded into `study`: the video as the API answers.
async fn animation_in(api: &crate::helpers::Api, study: i64) -> Value {
    let synthetic = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/synth/animation.mp4"
    ))
    .unwrap();
    let (status, video) = api
        .upload(study, synthetic, &[("title", "Animation")])
        .await;
    assert_eq!(status, 201, "{video}");
    video
}

/// A drag on the annotator's canvas from one point to another, in video pixels.
async fn drag(c: &Client, from: (f64, f64), to: (f64, f64)) {
    use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
    let rect = c
        .execute(
            "document.getElementById('stage').scrollIntoView({block: 'center'}); const r = document.getElementById('overlay').getBoundingClientRect(); return [r.left, r.top, r.width / 640];",
            vec![],
        )
        .await
        .unwrap();
    let (left, top, s) = (
        rect[0].as_f64().unwrap(),
        rect[1].as_f64().unwrap(),
        rect[2].as_f64().unwrap(),
    );
    let at = |(x, y): (f64, f64)| ((left + x * s).round(), (top + y * s).round());
    let ((x0, y0), (x1, y1)) = (at(from), at(to));
    let mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveTo {
            duration: None,
            x: x0,
            y: y0,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(150)),
            x: (x0 + x1) / 2.0,
            y: (y0 + y1) / 2.0,
        })
        .then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(150)),
            x: x1,
            y: y1,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    c.perform_actions(mouse).await.unwrap();
}

/// Waits until the track list shows `n` keyframes for `slot`.
async fn keyframes_listed(c: &Client, slot: &str, n: usize) {
    let xpath = format!("//button[@data-slot='{slot}']/span[@class='count' and text()='{n}']");
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::XPath(&xpath))
        .await
        .unwrap_or_else(|e| panic!("{slot} never listed {n} keyframes: {e}"));
}

fn near(a: &Value, b: f64) -> bool {
    (a.as_f64().unwrap() - b).abs() <= 2.0
}

/// An annotator draws a box at frame 0, steps to frame 30 with the keyboard (the number
/// shown is always the picture's), moves the box there, and the API interpolates frame 15
/// between the two; undo and redo go through the server; a reload shows the saved work.
#[tokio::test]
async fn an_annotator_draws_moves_and_undoes_boxes_frame_accurately() {
    use fantoccini::key::Key;
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let (_session, c, video) = annotator_on_an_animation(&app, &api, study).await;
    element(&c, "#annotator[data-ready='true']").await;
    assert_eq!(shown_frame(&c, 0).await, ("0".into(), 0));

    // Frame stepping: one, ten, back one; the picture agrees every time.
    keys(
        &c,
        &[Key::Right.into(), Key::Right.into(), Key::Right.into()],
    )
    .await;
    assert_eq!(shown_frame(&c, 3).await, ("3".into(), 3));
    keys(
        &c,
        &[Key::Shift.into(), Key::Right.into(), Key::Null.into()],
    )
    .await;
    assert_eq!(shown_frame(&c, 13).await, ("13".into(), 13));
    keys(&c, &[Key::Left.into()]).await;
    assert_eq!(shown_frame(&c, 12).await, ("12".into(), 12));
    keys(
        &c,
        &[
            Key::Shift.into(),
            Key::Left.into(),
            Key::Left.into(),
            Key::Null.into(),
        ],
    )
    .await;
    assert_eq!(shown_frame(&c, 0).await, ("0".into(), 0));

    // Person 1's body, drawn at frame 0.
    keys(&c, &['1']).await;
    element(
        &c,
        "#track-list button[data-slot='person1.body'][aria-pressed='true']",
    )
    .await;
    drag(&c, (100.0, 100.0), (200.0, 300.0)).await;
    element(&c, "#save-status[data-state='saved']").await;
    let scene = format!("/api/v1/videos/{video}/scene");
    let saved = api.get(&scene).await.1;
    let body = &saved["scene"]["tracks"][0];
    assert_eq!(body["slot"], "person1.body");
    let k0 = &body["keyframes"][0];
    assert!(
        k0["frame"] == 0 && near(&k0["x"], 100.0) && near(&k0["w"], 100.0) && near(&k0["h"], 200.0),
        "{k0}"
    );

    // Frame 30, and the box moved 90 pixels right there.
    keys(
        &c,
        &[
            Key::Shift.into(),
            Key::Right.into(),
            Key::Right.into(),
            Key::Right.into(),
            Key::Null.into(),
        ],
    )
    .await;
    assert_eq!(shown_frame(&c, 30).await, ("30".into(), 30));
    drag(&c, (150.0, 200.0), (240.0, 200.0)).await;
    keyframes_listed(&c, "person1.body", 2).await;
    element(&c, "#save-status[data-state='saved']").await;
    let regions = api.get(&format!("/api/v1/videos/{video}/regions")).await.1;
    let (at0, at15, at30) = (
        &regions["frames"][0][0],
        &regions["frames"][15][0],
        &regions["frames"][30][0],
    );
    assert!(near(&at30["x"], 190.0) && near(&at30["w"], 100.0), "{at30}");
    let mid = (at0["x"].as_f64().unwrap() + at30["x"].as_f64().unwrap()) / 2.0;
    assert!(
        (at15["x"].as_f64().unwrap() - mid).abs() < 0.01,
        "frame 15 lies halfway: {at15}"
    );

    // A state edited in place makes a state keyframe at this frame.
    click(&c, "#states fieldset[data-person='1'] input[name=waving]").await;
    element(&c, "#states fieldset[data-person='1'] .here:not([hidden])").await;
    element(&c, "#save-status[data-state='saved']").await;
    let saved = api.get(&scene).await.1;
    assert_eq!(saved["scene"]["states"][0]["keyframes"][0]["frame"], 30);
    assert_eq!(saved["scene"]["states"][0]["keyframes"][0]["waving"], true);

    // Undo the state and the move; redo the move.
    keys(&c, &[Key::Control.into(), 'z', 'z', Key::Null.into()]).await;
    keyframes_listed(&c, "person1.body", 1).await;
    element(&c, "#save-status[data-state='saved']").await;
    let saved = api.get(&scene).await.1;
    assert_eq!(
        saved["scene"]["tracks"][0]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        1,
        "{saved}"
    );
    assert!(
        saved["scene"]["states"][0]["keyframes"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    keys(
        &c,
        &[
            Key::Control.into(),
            Key::Shift.into(),
            'z',
            Key::Null.into(),
        ],
    )
    .await;
    keyframes_listed(&c, "person1.body", 2).await;
    element(&c, "#save-status[data-state='saved']").await;
    assert_eq!(
        api.get(&scene).await.1["scene"]["tracks"][0]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        2
    );

    // A reload shows the saved work.
    reload(&c).await;
    element(&c, "#annotator[data-ready='true']").await;
    keyframes_listed(&c, "person1.body", 2).await;
    assert_eq!(text_of(&c, "#save-status").await, "All changes saved");

    // Someone else saves meanwhile: the next edit is refused, the annotator is told and
    // offered a reload, which shows the other's work.
    let theirs = json!({"tracks": [{"slot": "box", "keyframes": [{"frame": 0, "x": 290, "y": 265, "w": 55, "h": 45}]}]});
    let version = api.get(&scene).await.1["version"].as_i64().unwrap();
    assert_eq!(
        api.put(&scene, json!({"version": version, "scene": theirs}))
            .await
            .0,
        200
    );
    keys(&c, &['k']).await;
    element(&c, "#save-status[data-state='conflict']").await;
    assert!(text_of(&c, "#conflict").await.contains("reload"));
    click(&c, "#reload").await;
    keyframes_listed(&c, "box", 1).await;
    element(&c, "#save-status[data-state='saved']").await;
    quit(c).await;
}

/// A job's page draws its loss and accuracy curves as the epochs come in over the event
/// stream, and shows the end of the job without a manual reload.
#[tokio::test]
async fn a_training_jobs_page_draws_its_curves_live() {
    let (app, api, study, dataset) = crate::jobs::demo(1).await;
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in_as_demo_admin(&c, &app).await;

    let (_, job) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": dataset, "config": crate::jobs::small(300, 40)}),
        )
        .await;
    let id = job["id"].as_i64().unwrap();
    c.goto(&app.url(&format!("/jobs/{id}"))).await.unwrap();
    // Three epochs in, both charts hold a line of three points.
    let drawn: Value = c
        .execute_async(
            r#"const done = arguments[arguments.length - 1];
               const t0 = performance.now();
               const check = () => {
                 const loss = document.querySelector('#loss-curve polyline');
                 const acc = document.querySelectorAll('#accuracy-curve polyline');
                 const n = loss ? loss.getAttribute('points').trim().split(' ').length : 0;
                 if (n >= 3 && acc.length === 2) done({ok: true, n, hidden: document.getElementById('curves').hidden,
                     summary: document.querySelector('#live .summary').textContent});
                 else if (performance.now() - t0 > 60000) done({ok: false, n});
                 else setTimeout(check, 100);
               };
               check();"#,
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(drawn["ok"], true, "{drawn}");
    assert_eq!(drawn["hidden"], false);
    assert!(
        drawn["summary"].as_str().unwrap().contains("epoch"),
        "{drawn}"
    );

    api.post(&format!("/api/v1/jobs/{id}/cancel"), json!({}))
        .await;
    c.wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::XPath("//strong[@id='status'][text()='cancelled']"))
        .await
        .expect("the page shows the job's end");
    quit(c).await;
}

#[tokio::test]
async fn the_replay_page_plays_the_video_with_the_models_target_beside_the_participants() {
    let (app, api, study, dataset) = crate::jobs::demo(1).await;
    let model = crate::models::trained(&api, study, dataset, crate::jobs::small(1, 40)).await;
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in_as_demo_admin(&c, &app).await;

    // From the model's page to the replay of the first video.
    c.goto(&app.url(&format!("/models/{model}"))).await.unwrap();
    click(&c, "a[href$='/replay']").await;
    click(&c, "#replay-form button").await;
    element(&c, "#stage[data-ready='true']").await;
    assert!(text_of(&c, "#agreement").await.contains("%"));
    assert!(
        !c.find_all(Locator::Css("#model-row rect"))
            .await
            .unwrap()
            .is_empty()
    );
    assert!(
        c.find_all(Locator::Css("#timeline .row"))
            .await
            .unwrap()
            .len()
            > 1
    );
    let points = element(&c, "#agreement-curve")
        .await
        .attr("points")
        .await
        .unwrap()
        .unwrap();
    assert!(points.split(' ').count() > 100, "{points}");

    // The first frame from 10 s on whose target region is in view: the page names the
    // model's target there and outlines its region in the model's yellow.
    let video = api.get(&format!("/api/v1/studies/{study}/videos")).await.1[0]["id"].clone();
    let replay = api
        .get(&format!("/api/v1/models/{model}/replay?video={video}"))
        .await
        .1;
    let regions = api.get(&format!("/api/v1/videos/{video}/regions")).await.1;
    let slots = regions["slots"].as_array().unwrap();
    let (k, r) = (300..replay["frames"].as_array().unwrap().len())
        .find_map(|k| {
            let slot = slots
                .iter()
                .position(|s| *s == replay["frames"][k]["region"])?;
            let r = &regions["frames"][k][slot];
            (!r.is_null()).then(|| (k, r.clone()))
        })
        .expect("a frame whose target is in view");
    let expected = &replay["frames"][k];
    let fps = replay["fps"].as_f64().unwrap();
    let shown: Value = c
        .execute_async(
            r#"const done = arguments[arguments.length - 1];
               const v = document.getElementById('stimulus');
               const canvas = document.getElementById('gaze');
               v.addEventListener('seeked', () => setTimeout(() => {
                 const g = canvas.getContext('2d');
                 done({frame: canvas.dataset.frame, target: canvas.dataset.target,
                       now: document.getElementById('now').textContent,
                       pixel: Array.from(g.getImageData(arguments[1], arguments[2], 1, 1).data)});
               }, 50), {once: true});
               v.currentTime = arguments[0];"#,
            vec![
                json!((k as f64 + 0.5) / fps),
                json!(r["x"].as_f64().unwrap().floor()),
                json!((r["y"].as_f64().unwrap() + r["h"].as_f64().unwrap() / 2.0).round()),
            ],
        )
        .await
        .unwrap();
    assert_eq!(shown["frame"], k.to_string(), "{shown}");
    assert_eq!(shown["target"], expected["target"], "{shown}");
    assert!(
        shown["now"]
            .as_str()
            .unwrap()
            .contains(expected["target"].as_str().unwrap()),
        "{shown}"
    );
    assert_eq!(shown["pixel"], json!([255, 221, 0, 255]), "{shown} {r}");

    the_cursor_follows_the_video(&c).await;
    quit(c).await;
}

/// A scene wiped by one request is brought back from the history panel: the annotator
/// restores the version before the wipe and the boxes are there again, on the page and in
/// the stored scene.
#[tokio::test]
async fn a_wiped_scene_is_restored_from_the_history_panel() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let video = api.fixture_video_in(study).await;
    let scene = format!("/api/v1/videos/{video}/scene");
    let work = json!({"tracks": [{"slot": "person1.body", "keyframes": [
        {"frame": 0, "x": 10, "y": 10, "w": 50, "h": 90},
        {"frame": 30, "x": 60, "y": 10, "w": 50, "h": 90}]}]});
    assert_eq!(
        api.put(&scene, json!({"version": 0, "scene": work}))
            .await
            .0,
        200
    );
    assert_eq!(
        api.put(&scene, json!({"version": 1, "scene": {"tracks": []}}))
            .await
            .0,
        200
    );

    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in(&c, &app.base, "ada@lab.example", PASSWORD).await;
    c.goto(&app.url(&format!("/videos/{video}/annotate")))
        .await
        .unwrap();
    element(&c, "#annotator[data-ready='true']").await;
    keyframes_listed(&c, "person1.body", 0).await;
    let history = text_of(&c, "#history").await;
    assert!(history.contains("ada@lab.example"), "{history}");
    click_away(&c, "#history tr[data-version='1'] button").await;
    element(&c, "#annotator[data-ready='true']").await;
    keyframes_listed(&c, "person1.body", 2).await;
    assert!(
        text_of(&c, "#history tr[data-version='3']")
            .await
            .contains("restore")
    );
    let (_, now) = api.get(&scene).await;
    assert_eq!(now["version"], 3);
    assert_eq!(
        now["scene"]["tracks"][0]["keyframes"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    quit(c).await;
}

/// The annotator page keeps editing through a server killed with `kill -9`: what was saved
/// before is there after the restart, and the edits made while the server was down are
/// retried by the page's queue and land, with no reload.
#[tokio::test]
async fn edits_made_while_the_server_is_down_are_retried_and_land_after_a_restart() {
    let (_dir, data, token) = crate::abuse::admin_folder().await;
    // A fixed port, so the open page finds the restarted server where it left it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let bind = format!("127.0.0.1:{port}");
    let flags = ["--bind", bind.as_str()];
    let server = crate::abuse::Server::spawn(&data, &token, &flags).await;
    let api = server.api.clone();
    let (_, study) = api.post("/api/v1/studies", json!({"name": "Crash"})).await;
    let synthetic = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/synth/animation.mp4"
    ))
    .unwrap();
    let video = api
        .upload(study["id"].as_i64().unwrap(), synthetic, &[])
        .await
        .1["id"]
        .as_i64()
        .unwrap();

    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in(&c, &server.base, "admin@lab.example", PASSWORD).await;
    c.goto(&format!("{}/videos/{video}/annotate", server.base))
        .await
        .unwrap();
    element(&c, "#annotator[data-ready='true']").await;
    keys(&c, &['1']).await;
    drag(&c, (100.0, 100.0), (200.0, 300.0)).await;
    element(&c, "#save-status[data-state='saved']").await;

    // The server dies; the annotator goes on: ten frames on, a box moved there.
    let mut server = server;
    server.child.start_kill().unwrap();
    server.child.wait().await.unwrap();
    use fantoccini::key::Key;
    keys(
        &c,
        &[Key::Shift.into(), Key::Right.into(), Key::Null.into()],
    )
    .await;
    drag(&c, (150.0, 200.0), (240.0, 200.0)).await;
    keyframes_listed(&c, "person1.body", 2).await;
    element(&c, "#save-status[data-state='unsaved']").await;

    let server = crate::abuse::Server::spawn(&data, &token, &flags).await;
    c.wait()
        .at_most(Duration::from_secs(60))
        .for_element(Locator::Css("#save-status[data-state='saved']"))
        .await
        .expect("the queued edit is retried and saved");
    let (_, stored) = server
        .api
        .get(&format!("/api/v1/videos/{video}/scene"))
        .await;
    let frames: Vec<u64> = stored["scene"]["tracks"][0]["keyframes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, [0, 10], "{stored}");
    quit(c).await;
}

/// A draft questionnaire in `study` over two uploaded videos (A and B, conditions named
/// `names`), with `fields` (title, statements, language …) as given; its id.
async fn two_video_draft(
    api: &crate::helpers::Api,
    study: i64,
    names: [&str; 2],
    fields: Value,
) -> i64 {
    let mut videos = Vec::new();
    for title in ["A", "B"] {
        let v = api
            .upload(study, crate::helpers::fixture_video(), &[("title", title)])
            .await;
        videos.push(v.1["id"].as_i64().unwrap());
    }
    let mut draft = fields;
    draft["conditions"] = json!([{"name": names[0], "label": "", "video_id": videos[0]},
                                 {"name": names[1], "label": "", "video_id": videos[1]}]);
    api.post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
        .await
        .1["id"]
        .as_i64()
        .unwrap()
}

/// Publishes questionnaire `id`; its public slug.
async fn publish(api: &crate::helpers::Api, id: i64) -> String {
    api.post(&format!("/api/v1/questionnaires/{id}/publish"), json!({}))
        .await
        .1["slug"]
        .as_str()
        .unwrap()
        .to_owned()
}

/// Plays the respondent's current video to its end (muted, 2 s) and continues.
async fn watch_to_the_end(c: &Client) {
    element(c, "video#stimulus").await;
    c.execute(
        "const v = document.getElementById('stimulus'); v.muted = true; v.play();",
        vec![],
    )
    .await
    .unwrap();
    c.wait()
        .at_most(Duration::from_secs(20))
        .for_element(Locator::Css("#continue:not([disabled])"))
        .await
        .unwrap();
    click(c, "#continue").await;
    element(c, "form#answers").await;
}

/// Chooses `value` for the statement at `index` (0-based) on the page shown.
async fn choose(c: &Client, index: usize, value: u8) {
    c.execute(
        "document.querySelectorAll('fieldset.likert')[arguments[0]]
           .querySelector(`input[value='${arguments[1]}']`).click();",
        vec![json!(index), json!(value)],
    )
    .await
    .unwrap();
}

/// The values chosen on the page shown, per statement (0 for none).
async fn chosen(c: &Client) -> Value {
    c.execute(
        "return [...document.querySelectorAll('fieldset.likert')].map(f => {
           const on = f.querySelector('input:checked'); return on ? parseInt(on.value, 10) : 0; });",
        vec![],
    )
    .await
    .unwrap()
}

/// On a phone, in German, with the questionnaire's own answer labels: a respondent answers
/// the first video, half-answers the second, goes back, finds the first page's answers,
/// changes one, comes forward without watching again to the half-answered page as they
/// left it, and submits. The database holds every answer once, the changed one changed.
#[tokio::test]
async fn a_respondent_goes_back_on_a_phone_in_german_and_keeps_every_answer() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let labels = ["nie", "selten", "manchmal", "oft", "immer"];
    let fields = json!({"title": "Roboterblick", "statements": ["Der Roboter sah die richtige Person an.", "Der Roboter wirkte aufmerksam."],
        "language": "de", "anchors": labels});
    let id = two_video_draft(&api, study, ["children model", "adult model"], fields).await;
    let slug = publish(&api, id).await;

    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = phone(port, profile.path()).await;
    c.goto(&app.url(&format!("/q/{slug}"))).await.unwrap();
    let lang = c
        .execute("return document.documentElement.lang;", vec![])
        .await
        .unwrap();
    assert_eq!(lang, "de");
    assert_eq!(text_of(&c, "#decline").await, "Ich stimme nicht zu");
    click(&c, "form[action$='/start'] button").await;
    fill(&c, "#age", "27").await;
    assert!(text_of(&c, "fieldset").await.contains("weiblich"));
    click(&c, "input[name=gender][value=female]").await;
    click(&c, "form[action$='/demographics'] button").await;

    watch_to_the_end(&c).await;
    let anchors: Vec<String> = {
        let small = c
            .find_all(Locator::Css("fieldset.likert:first-of-type small"))
            .await
            .unwrap();
        let mut words = Vec::new();
        for s in small {
            words.push(s.text().await.unwrap());
        }
        words
    };
    assert_eq!(anchors, labels, "the questionnaire's own labels");
    assert!(
        c.find(Locator::Css("#back")).await.is_err(),
        "no Back on the first page"
    );
    choose(&c, 0, 4).await;
    choose(&c, 1, 4).await;
    assert_eq!(text_of(&c, "#answers-done").await, "Weiter");
    click(&c, "#answers-done").await;

    watch_to_the_end(&c).await;
    choose(&c, 0, 2).await;
    assert_eq!(text_of(&c, "#back").await, "Zurück");
    click(&c, "#back").await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::XPath(
            "//div[@class='steps']/span[text()='Schritt 3 von 6']",
        ))
        .await
        .unwrap();
    assert_eq!(
        chosen(&c).await,
        json!([4, 4]),
        "the answers given are shown"
    );
    choose(&c, 0, 1).await;
    click(&c, "#answers-done").await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::XPath(
            "//div[@class='steps']/span[text()='Schritt 5 von 6']",
        ))
        .await
        .unwrap();
    assert!(
        c.find(Locator::Css("video#stimulus")).await.is_err(),
        "the second video is not shown again"
    );
    assert_eq!(
        chosen(&c).await,
        json!([2, 0]),
        "the half-answered page as it was left"
    );
    choose(&c, 1, 5).await;
    assert_eq!(text_of(&c, "#answers-done").await, "Absenden");
    click(&c, "#answers-done").await;
    assert_eq!(text_of(&c, "section[role=status] h2").await, "Vielen Dank!");
    let width: Value = c
        .execute(
            "return document.documentElement.scrollWidth <= window.innerWidth + 1;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(width, true);

    let rows: Vec<(i64, i64, i64)> = gazelab::on_db!(&app.store.db, |e| sqlx::query_as(
        "SELECT c.position, a.position, a.value FROM answers a JOIN questionnaire_conditions c ON c.id = a.condition_id",
    )
    .fetch_all(e)
    .await)
    .unwrap();
    let order: String = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT CAST(video_order AS TEXT) FROM responses"
    )
    .fetch_one(e)
    .await)
    .unwrap();
    let order: Vec<i64> = serde_json::from_str(&order).unwrap();
    let values = |watched: usize| {
        let mut v: Vec<(i64, i64)> = rows
            .iter()
            .filter(|r| r.0 == order[watched])
            .map(|r| (r.1, r.2))
            .collect();
        v.sort();
        v
    };
    assert_eq!(rows.len(), 4, "every answer once");
    assert_eq!(values(0), vec![(0, 1), (1, 4)], "the first page, changed");
    assert_eq!(values(1), vec![(0, 2), (1, 5)]);
    quit(c).await;
}

/// An experimenter previews a draft in the browser, page by page as a respondent would
/// see it, the video included; nothing is stored.
#[tokio::test]
async fn an_experimenter_previews_a_draft_in_the_browser_and_nothing_is_stored() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let fields =
        json!({"title": "Robot gaze", "statements": ["The robot looked at the right person."]});
    let id = two_video_draft(&api, study, ["", ""], fields).await;

    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in(&c, &app.base, "ada@lab.example", PASSWORD).await;
    c.goto(&app.url(&format!("/questionnaires/{id}")))
        .await
        .unwrap();
    click(&c, "#preview").await;
    element(&c, "#preview-banner").await;
    click(&c, "form button[type=submit]").await;
    fill(&c, "#age", "40").await;
    click(&c, "input[name=gender][value=male]").await;
    click(&c, "form.card button[type=submit]").await;
    for round in 0..2 {
        watch_to_the_end(&c).await;
        choose(&c, 0, 3).await;
        if round == 1 {
            // Back and forward again, as a respondent may.
            click_away(&c, "#back").await;
            element(&c, "form#answers").await;
            click(&c, "#answers-done").await;
            watch_to_the_end(&c).await;
            choose(&c, 0, 3).await;
        }
        click(&c, "#answers-done").await;
    }
    assert!(
        text_of(&c, "section[role=status] h2")
            .await
            .contains("Thank you")
    );
    element(&c, "#preview-banner").await;
    let stored: i64 = gazelab::on_db!(&app.store.db, |e| sqlx::query_scalar(
        "SELECT (SELECT COUNT(*) FROM responses) + (SELECT COUNT(*) FROM answers)",
    )
    .fetch_one(e)
    .await)
    .unwrap();
    assert_eq!(stored, 0, "a preview stores nothing");
    quit(c).await;
}

/// For small hands: the picture zooms (and a box drawn zoomed lands at the right video
/// pixels), a locked track cannot be moved, a hidden one is not drawn and stays hidden
/// after a reload, and the timeline zooms so a click at its end is a frame a quarter in.
#[tokio::test]
async fn an_annotator_zooms_the_picture_and_the_timeline_and_hides_and_locks_tracks() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let synthetic = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/synth/animation.mp4"
    ))
    .unwrap();
    let video = api
        .upload(study, synthetic, &[("title", "Animation")])
        .await
        .1["id"]
        .as_i64()
        .unwrap();
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    log_in(&c, &app.base, "ada@lab.example", PASSWORD).await;
    let page = app.url(&format!("/videos/{video}/annotate"));
    c.goto(&page).await.unwrap();
    element(&c, "#annotator[data-ready='true']").await;
    click(&c, "#zoom-in").await;
    click(&c, "#zoom-in").await;
    assert_eq!(
        text_of(&c, "#zoom-level").await.replace('\u{a0}', " "),
        "225 %"
    );
    let grown = c
        .execute(
            "const s = document.getElementById('stage');
             s.scrollLeft = 0; s.scrollTop = 0;
             return document.getElementById('overlay').getBoundingClientRect().width / s.clientWidth;",
            vec![],
        )
        .await
        .unwrap();
    assert!((grown.as_f64().unwrap() - 2.25).abs() < 0.02, "{grown}");
    keys(&c, &['1']).await;
    drag(&c, (40.0, 40.0), (100.0, 120.0)).await;
    element(&c, "#save-status[data-state='saved']").await;
    let scene = format!("/api/v1/videos/{video}/scene");
    let k0 = api.get(&scene).await.1["scene"]["tracks"][0]["keyframes"][0].clone();
    assert!(
        near(&k0["x"], 40.0)
            && near(&k0["y"], 40.0)
            && near(&k0["w"], 60.0)
            && near(&k0["h"], 80.0),
        "drawn zoomed, stored in video pixels: {k0}"
    );

    // Locked: a drag on the box moves nothing, and says why.
    click(&c, "#track-list [data-lock='person1.body']").await;
    drag(&c, (70.0, 80.0), (90.0, 100.0)).await;
    assert!(text_of(&c, "#save-status").await.contains("locked"));
    let still = api.get(&scene).await.1["scene"]["tracks"][0]["keyframes"].clone();
    assert_eq!(still.as_array().unwrap().len(), 1, "{still}");
    assert!(near(&still[0]["x"], 40.0), "{still}");

    // Hidden: the box's left edge is no longer drawn; the choice survives a reload.
    let edge_drawn = |c: Client| async move {
        c.execute(
            "const o = document.getElementById('overlay');
             const px = o.getContext('2d').getImageData(37, 60, 7, 40).data;
             for (let i = 3; i < px.length; i += 4) if (px[i] > 0) return true;
             return false;",
            vec![],
        )
        .await
        .unwrap()
    };
    assert_eq!(edge_drawn(c.clone()).await, true);
    click(&c, "#track-list [data-hide='person1.body']").await;
    assert_eq!(edge_drawn(c.clone()).await, false);
    reload(&c).await;
    element(&c, "#annotator[data-ready='true']").await;
    element(
        &c,
        "#track-list [data-hide='person1.body'][aria-pressed='true']",
    )
    .await;
    element(
        &c,
        "#track-list [data-lock='person1.body'][aria-pressed='true']",
    )
    .await;
    // Unlocked but hidden: still not changed unseen.
    click(&c, "#track-list [data-lock='person1.body']").await;
    c.execute(
        "const s = document.getElementById('stage'); s.scrollLeft = 0; s.scrollTop = 0;",
        vec![],
    )
    .await
    .unwrap();
    drag(&c, (150.0, 150.0), (200.0, 200.0)).await;
    assert!(text_of(&c, "#save-status").await.contains("hidden"));
    let unseen = api.get(&scene).await.1["scene"]["tracks"][0]["keyframes"].clone();
    assert_eq!(unseen, still, "a hidden track is not redrawn");

    // The timeline, zoomed twice around frame 0, ends a quarter into the video.
    click(&c, "#timeline-in").await;
    click(&c, "#timeline-in").await;
    let frames = c
        .execute(
            "const t = document.getElementById('timeline'), r = t.getBoundingClientRect();
             const at = (t.width - 5) * r.width / t.width;
             t.dispatchEvent(new MouseEvent('click', {clientX: r.left + at, clientY: r.top + 2, bubbles: true}));
             return parseInt(document.getElementById('annotator').dataset.frames, 10);",
            vec![],
        )
        .await
        .unwrap()
        .as_i64()
        .unwrap();
    let shown: i64 = text_of(&c, "#frame-no").await.parse().unwrap();
    assert!(
        (shown - frames / 4).abs() <= 2,
        "frame {shown} of {frames}: the zoomed window is the first quarter"
    );
    click(&c, "#timeline-all").await;
    quit(c).await;
}

/// A second annotator opens a video someone annotated (shown read-only), starts her own,
/// draws person 1 elsewhere; the experimenter's agreement page shows where they disagree,
/// and a click on the disagreement timeline opens both in the annotator at that frame, hers
/// drawn dotted over the reference.
#[tokio::test]
async fn a_second_annotator_draws_her_own_and_the_agreement_page_opens_both_at_a_frame() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let uploaded = animation_in(&api, study).await;
    let (video, frames) = (
        uploaded["id"].as_i64().unwrap(),
        uploaded["frame_count"].as_i64().unwrap(),
    );
    let scene = format!("/api/v1/videos/{video}/scene");
    let reference = json!({"tracks": [{"slot": "person1.body", "keyframes": [{"frame": 0, "x": 100, "y": 100, "w": 100, "h": 200}]}]});
    let (status, saved) = api
        .put(&scene, json!({"version": 0, "scene": reference}))
        .await;
    assert_eq!(status, 200, "{saved}");
    let first = saved["annotation_id"].as_i64().unwrap();
    let (_session, c) = annotator_as_ann(&app, &api, study, video).await;
    element(&c, "#annotator[data-ready='true'][data-readonly='true']").await;
    // The reference is not hers: a drag changes nothing.
    drag(&c, (300.0, 100.0), (400.0, 300.0)).await;
    assert!(
        text_of(&c, "#save-status")
            .await
            .contains("another annotator's")
    );
    click(&c, "#start-empty button").await;
    element(&c, "#annotator[data-ready='true'][data-readonly='false']").await;
    drag(&c, (300.0, 100.0), (400.0, 300.0)).await;
    keyframes_listed(&c, "person1.body", 1).await;
    element(&c, "#save-status[data-state='saved']").await;
    let (_, list) = api
        .get(&format!("/api/v1/videos/{video}/annotations"))
        .await;
    let second = list[1]["id"].as_i64().unwrap();
    assert_eq!(list[1]["owner"], "ann@lab.example");
    let (_, hers) = api.get(&format!("{scene}?annotation={second}")).await;
    let k = &hers["scene"]["tracks"][0]["keyframes"][0];
    assert!(near(&k["x"], 300.0) && near(&k["w"], 100.0), "{hers}");
    assert_eq!(
        api.get(&scene).await.1["scene"]["tracks"][0]["keyframes"][0]["x"],
        100.0,
        "the reference is as it was"
    );

    let (_experimenter_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let e = browser(port, profile.path()).await;
    log_in(&e, &app.base, "ada@lab.example", PASSWORD).await;
    e.goto(&app.url(&format!("/videos/{video}/agreement")))
        .await
        .unwrap();
    let row = text_of(&e, "#slots tr[data-slot='person1.body']").await;
    assert!(
        row.contains("0.00"),
        "boxes 200 px apart do not overlap: {row}"
    );
    element(
        &e,
        "tr[data-slot='person1.body'] svg.stretches rect.low-overlap",
    )
    .await;
    element(&e, "tr[data-slot='person1.body'] svg.stretches")
        .await
        .click()
        .await
        .unwrap();
    element(&e, "#annotator[data-ready='true'][data-compared='true']").await;
    let url = e.current_url().await.unwrap();
    let query: std::collections::HashMap<_, _> = url.query_pairs().into_owned().collect();
    assert_eq!(query["annotation"], first.to_string());
    assert_eq!(query["compare"], second.to_string());
    let at: i64 = query["frame"].parse().unwrap();
    // A pixel of the row spans a few frames.
    assert!(
        (at - frames / 2).abs() <= frames / 100,
        "the middle of the row: frame {at} of {frames}"
    );
    let (number, _) = shown_frame(&e, at as u32).await;
    assert_eq!(number, at.to_string());
    assert!(text_of(&e, "#comparing").await.contains("ann@lab.example"));
}

/// A page opened before the video had any annotation starts the reference with its first
/// save and keeps saving into that annotation when an experimenter makes another one the
/// reference meanwhile: nothing lands in the other, nothing is dropped.
#[tokio::test]
async fn the_annotator_keeps_saving_into_its_own_annotation_when_the_reference_changes() {
    let app = spawn_app().await;
    let (api, study) = app.experimenter_study().await;
    let (_session, c, video) = annotator_on_an_animation(&app, &api, study).await;
    element(&c, "#annotator[data-ready='true'][data-readonly='false']").await;
    drag(&c, (100.0, 100.0), (200.0, 300.0)).await;
    keyframes_listed(&c, "person1.body", 1).await;
    element(&c, "#save-status[data-state='saved']").await;
    let annotations = format!("/api/v1/videos/{video}/annotations");
    let (_, list) = api.get(&annotations).await;
    let hers = list[0]["id"].as_i64().unwrap();
    let (status, mine) = api.post(&annotations, json!({})).await;
    assert_eq!(status, 201, "{mine}");
    let mine = mine["id"].as_i64().unwrap();
    let (status, _) = api
        .post(&format!("{annotations}/{mine}/reference"), json!({}))
        .await;
    assert_eq!(status, 200);

    keys(&c, &['x']).await;
    drag(&c, (400.0, 50.0), (450.0, 90.0)).await;
    keyframes_listed(&c, "box", 1).await;
    element(&c, "#save-status[data-state='saved']").await;
    let scene = format!("/api/v1/videos/{video}/scene");
    let (_, saved) = api.get(&format!("{scene}?annotation={hers}")).await;
    assert_eq!(
        saved["scene"]["tracks"].as_array().unwrap().len(),
        2,
        "{saved}"
    );
    let (_, reference) = api.get(&scene).await;
    assert_eq!(reference["annotation_id"], mine);
    assert!(reference["scene"]["tracks"].as_array().unwrap().is_empty());
}

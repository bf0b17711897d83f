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

/// chromedriver on a free port, ready once it says so on stdout.
async fn chromedriver() -> (Child, u16) {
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
        .kill_on_drop(true)
        .spawn()
        .expect("chromedriver starts");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    while let Some(line) = lines.next_line().await.unwrap() {
        if line.contains("started successfully") {
            tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
            return (child, port);
        }
    }
    panic!("chromedriver exited before it was ready");
}

async fn browser(port: u16, profile: &std::path::Path) -> Client {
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
        "--window-size=1280,900",
    ];
    let mut args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    args.push(format!("--user-data-dir={}", profile.display()));
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({ "binary": CHROMIUM, "args": args }),
    );
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .expect("a Chromium session")
}

/// Waits for an element, as a user waits for the next page. Pick selectors that exist only
/// on the page being waited for, so an element of the page being left is never taken.
async fn element(c: &Client, css: &str) -> fantoccini::elements::Element {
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
    c.find(Locator::Css("#file"))
        .await
        .unwrap()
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
    c.close().await.unwrap();
}

#[tokio::test]
async fn an_experimenter_imports_eyelink_files_and_reads_the_quality_page() {
    let app = spawn_app().await;
    gazelab::demo::seed(&app.store).await.unwrap();
    let (_driver, port) = chromedriver().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(port, profile.path()).await;
    let files = tempfile::tempdir().unwrap();
    let asc = String::from_utf8(gazelab::eyelink::writer::write_asc(
        &gazelab::eyelink::writer::example_session(2.0, 1000.0, 30.0),
    ))
    .unwrap();
    let path = files.path().join("A03.asc");
    std::fs::write(
        &path,
        asc.replace("VIDEO_START example", "VIDEO_START browser"),
    )
    .unwrap();

    c.goto(&app.url("/login")).await.unwrap();
    fill(&c, "#email", gazelab::demo::DEMO_EMAIL).await;
    fill(&c, "#password", gazelab::demo::DEMO_PASSWORD).await;
    click(&c, "form[action='/login'] button").await;
    element(&c, "header .who").await;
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
    assert_eq!(gaps, 0, "two seconds without a blink have no gaps");
    c.close().await.unwrap();
}

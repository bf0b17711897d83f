//! The README's commands, run as written: a newcomer's first commands must work. The fenced
//! shell commands of its "Two commands" and "Running it for real" sections are read from the
//! README itself and run one by one with bash, in a fresh working folder, with only these
//! stand-ins:
//! - the binary this test suite built for `cargo run --release --` and
//!   `target/release/gazelab` (and, through `GAZELAB_BIN`, inside `scripts/demo.sh`);
//!   `cargo build --release` is therefore not run again;
//! - a port the system picks for the fixed ones (`GAZELAB_BIND`, and `0.0.0.0:8080` in the
//!   text), a folder under the temporary one for `/srv/gazelab`;
//! - `scripts/` of this repository, linked into the working folder.
//!
//! The test command itself (`scripts/test.sh`) is what runs this test: it is checked to be
//! what CI runs rather than run again.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use serde_json::{Value, json};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

use crate::helpers::{Api, login_at};

const BIN: &str = env!("CARGO_BIN_EXE_gazelab");
const REPO: &str = env!("CARGO_MANIFEST_DIR");

/// The command lines of the fenced `sh` blocks under the README's heading `## {section}`,
/// block by block.
fn blocks(readme: &str, section: &str) -> Vec<Vec<String>> {
    let start = readme
        .find(&format!("\n## {section}\n"))
        .unwrap_or_else(|| panic!("the README has a section \"{section}\""));
    let body = &readme[start + section.len() + 5..];
    let body = &body[..body.find("\n## ").unwrap_or(body.len())];
    let mut out = Vec::new();
    let mut current: Option<Vec<String>> = None;
    for line in body.lines() {
        match (&mut current, line.trim_end()) {
            (None, "```sh") => current = Some(Vec::new()),
            (Some(_), "```") => out.push(current.take().unwrap()),
            (Some(lines), command) if !command.trim().is_empty() => lines.push(command.to_owned()),
            _ => {}
        }
    }
    out
}

/// A README command line with the stand-ins of the module's comment.
fn as_run_here(line: &str, root: &Path) -> String {
    line.replace("cargo run --release --", BIN)
        .replace("target/release/gazelab", BIN)
        .replace("0.0.0.0:8080", "127.0.0.1:0")
        .replace(
            "/srv/gazelab",
            &root.join("srv/gazelab").display().to_string(),
        )
}

/// A fresh working folder with the repository's `scripts/`.
fn working_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::os::unix::fs::symlink(Path::new(REPO).join("scripts"), dir.path().join("scripts"))
        .unwrap();
    dir
}

fn command(line: &str, dir: &Path) -> Command {
    let mut c = Command::new("bash");
    c.args(["-euo", "pipefail", "-c", line])
        .current_dir(dir)
        .env("GAZELAB_BIN", BIN)
        .env("GAZELAB_BIND", "127.0.0.1:0")
        .stdin(Stdio::null())
        .kill_on_drop(true);
    c
}

/// Runs a command that ends by itself; its standard output.
async fn run(line: &str, dir: &Path) -> String {
    let out = command(line, dir).output().await.unwrap();
    assert!(
        out.status.success(),
        "README command `{line}` failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Starts a command that serves; the server and the address it printed.
async fn serve(line: &str, dir: &Path) -> (Child, String) {
    let mut child = command(line, dir).stdout(Stdio::piped()).spawn().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let started = Instant::now();
    loop {
        let line_out = tokio::time::timeout(Duration::from_secs(600), lines.next_line())
            .await
            .unwrap_or_else(|_| panic!("README command `{line}` printed no address"))
            .unwrap()
            .unwrap_or_else(|| panic!("README command `{line}` stopped before serving"));
        if let Some(at) = line_out.split(" at http://").nth(1) {
            let base = format!("http://{}", at.trim_end_matches('/'));
            // The rest of its output is not read; keep the pipe drained.
            tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
            let health = reqwest::get(format!("{base}/healthz")).await.unwrap();
            assert_eq!(health.status(), StatusCode::OK, "{line}: /healthz");
            assert!(started.elapsed() < Duration::from_secs(600));
            return (child, base);
        }
    }
}

/// Runs a block: every line but the last to its end, the last as the server.
async fn run_block(block: &[String], dir: &Path) -> (Vec<String>, Child, String) {
    let (last, before) = block.split_last().expect("a block has a command");
    let mut outputs = Vec::new();
    for line in before {
        if line.trim_start().starts_with("cargo build --release") {
            continue;
        }
        outputs.push(run(&as_run_here(line, dir), dir).await);
    }
    let (child, base) = serve(&as_run_here(last, dir), dir).await;
    (outputs, child, base)
}

/// An API client for the logged-in browser session, through a token made with it.
async fn api_of(base: &str, email: &str, password: &str) -> Api {
    let browser = login_at(base, email, password)
        .await
        .unwrap_or_else(|r| panic!("{email} cannot log in: {}", r.status()));
    let created: Value = browser
        .client
        .post(format!("{base}/api/v1/tokens"))
        .header("x-csrf-token", &browser.csrf)
        .json(&json!({"name": "readme"}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    Api::with_token(base, created["secret"].as_str().expect("a token"))
}

/// The demo's inference: its first model trains on start, then predict, the robot stream and
/// the replay answer.
async fn demo_inference_works(api: &Api, base: &str) {
    let (_, studies) = api.get("/api/v1/studies").await;
    let study = studies[0]["id"].as_i64().unwrap();
    let started = Instant::now();
    let model = loop {
        let (_, models) = api.get(&format!("/api/v1/studies/{study}/models")).await;
        if let Some(m) = models.as_array().and_then(|m| m.first()) {
            break m["id"].as_i64().unwrap();
        }
        let (_, jobs) = api.get(&format!("/api/v1/studies/{study}/jobs")).await;
        assert!(
            !jobs.to_string().contains("\"failed\""),
            "the demo's first model failed to train: {jobs}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(900),
            "the demo's first model is not trained yet: {jobs}"
        );
        tokio::time::sleep(Duration::from_secs(2)).await;
    };
    let (_, videos) = api.get(&format!("/api/v1/studies/{study}/videos")).await;
    let video = videos[0]["id"].as_i64().unwrap();
    let (_, features) = api.get(&format!("/api/v1/videos/{video}/features")).await;
    let frames: Vec<Vec<f32>> = serde_json::from_value(features["frames"].clone()).unwrap();
    let (status, predicted) = api
        .post(
            &format!("/api/v1/models/{model}/predict"),
            json!({"windows": [&frames[100..130]]}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "predict: {predicted}");
    assert!(
        predicted["predictions"][0]["target"].is_string(),
        "{predicted}"
    );

    let mut request = format!(
        "{}/api/v1/models/{model}/stream",
        base.replacen("http", "ws", 1)
    )
    .into_client_request()
    .unwrap();
    request.headers_mut().insert(
        "authorization",
        format!("Bearer {}", api.token()).parse().unwrap(),
    );
    let (mut socket, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    let mut last = Value::Null;
    for (seq, frame) in frames[200..230].iter().enumerate() {
        socket
            .send(Message::text(
                json!({"features": frame, "seq": seq}).to_string(),
            ))
            .await
            .unwrap();
        last =
            serde_json::from_str(socket.next().await.unwrap().unwrap().to_text().unwrap()).unwrap();
    }
    assert_eq!(
        last["status"], "ok",
        "the stream decides after 30 frames: {last}"
    );

    let replay = api
        .request(
            reqwest::Method::GET,
            &format!("/models/{model}/replay?video={video}"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(replay.status(), StatusCode::OK, "the replay page");
    let (status, frames) = api
        .get(&format!("/api/v1/models/{model}/replay?video={video}"))
        .await;
    assert_eq!(status, StatusCode::OK, "{frames}");
}

#[tokio::test]
async fn the_readme_commands_work_as_written() {
    let readme = std::fs::read_to_string(PathBuf::from(REPO).join("README.md")).unwrap();

    let two = blocks(&readme, "Two commands");
    assert_eq!(
        two.len(),
        2,
        "the demo's command and the tests' command: {two:?}"
    );
    let test_command = two[1].join("\n");
    let ci = std::fs::read_to_string(PathBuf::from(REPO).join(".ci/run")).unwrap();
    assert!(
        ci.lines().any(|l| l.trim() == test_command),
        "CI runs the README's test command `{test_command}`"
    );

    let dir = working_folder();
    let (_, demo, base) = run_block(&two[0], dir.path()).await;
    assert!(
        dir.path().join("demo-data/gazelab.db").is_file(),
        "the demo's data folder is ./demo-data"
    );
    let api = api_of(
        &base,
        gazelab::demo::DEMO_EMAIL,
        gazelab::demo::DEMO_PASSWORD,
    )
    .await;
    demo_inference_works(&api, &base).await;
    drop(demo);

    let real = blocks(&readme, "Running it for real");
    assert_eq!(real.len(), 2, "serving, then backing up: {real:?}");
    let dir = working_folder();
    let (outputs, server, base) = run_block(&real[0], dir.path()).await;
    let created = outputs
        .iter()
        .find(|o| o.contains("created admin account"))
        .expect("`gazelab user add` says what it created");
    let password = created
        .lines()
        .find_map(|l| l.strip_prefix("password: "))
        .expect("and prints the password it generated");
    let email = created
        .split_whitespace()
        .nth(3)
        .expect("created admin account EMAIL (id N)");
    login_at(&base, email, password)
        .await
        .unwrap_or_else(|r| panic!("the new admin cannot log in: {}", r.status()));
    // The backup and its restore, while the server runs.
    let mut said = Vec::new();
    for line in &real[1] {
        said.push(run(&as_run_here(line, dir.path()), dir.path()).await);
    }
    assert!(said[0].contains("backed up"), "{said:?}");
    assert!(said[1].contains("every SHA-256 checked"), "{said:?}");
    assert!(dir.path().join("srv/gazelab-restored/gazelab.db").is_file());
    drop(server);
}

//! The command line a newcomer and an admin use.

use std::io::Write;
use std::process::{Command, Stdio};

use tokio::io::{AsyncBufReadExt, BufReader};

const BIN: &str = env!("CARGO_BIN_EXE_gazelab");

#[tokio::test]
async fn user_add_takes_the_password_from_stdin_and_the_account_can_log_in() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut child = Command::new(BIN)
        .args([
            "user",
            "add",
            "--email",
            "Eve@Lab.example",
            "--role",
            "experimenter",
            "--data-dir",
        ])
        .arg(&data)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"a piped password\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        stdout.contains("created experimenter account eve@lab.example")
            && !stdout.contains("password:"),
        "{stdout}"
    );

    let store = gazelab::store::Store::open(&data).await.unwrap();
    let (user, hash) = gazelab::store::users::credentials(&store.db, "eve@lab.example")
        .await
        .unwrap()
        .unwrap();
    assert_eq!(user.role, gazelab::account::Role::Experimenter);
    assert!(gazelab::account::Password::new("a piped password").verify(&hash));
}

#[test]
fn user_add_without_stdin_generates_and_prints_a_password() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(BIN)
        .args([
            "user",
            "add",
            "--email",
            "ann@lab.example",
            "--role",
            "annotator",
            "--data-dir",
        ])
        .arg(dir.path())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let password = stdout
        .lines()
        .find_map(|l| l.strip_prefix("password: "))
        .expect("a generated password is printed");
    assert!(password.len() >= 10);
}

#[test]
fn user_add_refuses_a_wrong_role_or_a_taken_email() {
    let dir = tempfile::tempdir().unwrap();
    let add = |email: &str, role: &str| {
        Command::new(BIN)
            .args([
                "user",
                "add",
                "--email",
                email,
                "--role",
                role,
                "--data-dir",
            ])
            .arg(dir.path())
            .stdin(Stdio::null())
            .output()
            .unwrap()
    };
    let wrong = add("x@lab.example", "superuser");
    assert!(!wrong.status.success());
    assert!(
        String::from_utf8_lossy(&wrong.stderr)
            .contains("role must be admin, experimenter or annotator")
    );
    assert!(add("x@lab.example", "admin").status.success());
    let again = add("X@lab.example", "admin");
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));
}

/// The README's first command, on a random port: it prints where it serves and the login.
#[tokio::test]
async fn demo_serves_a_fresh_folder_and_prints_the_login() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = tokio::process::Command::new(BIN)
        .args(["demo", "--bind", "127.0.0.1:0", "--data-dir"])
        .arg(dir.path().join("demo"))
        .stdout(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let serving = lines
        .next_line()
        .await
        .unwrap()
        .expect("the address is printed");
    let login = lines
        .next_line()
        .await
        .unwrap()
        .expect("the login is printed");
    let url = serving
        .split("at ")
        .nth(1)
        .unwrap()
        .trim_end_matches('/')
        .to_owned();
    assert!(
        login.contains(gazelab::demo::DEMO_EMAIL) && login.contains(gazelab::demo::DEMO_PASSWORD)
    );
    let health = reqwest::get(format!("{url}/healthz")).await.unwrap();
    assert_eq!(health.status(), 200);
    child.kill().await.unwrap();
}

/// `gazelab import` on a folder: each file goes to the participant its name gives.
#[tokio::test]
async fn import_reads_a_folder_and_refuses_the_same_files_twice() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let store = gazelab::store::Store::open(&data).await.unwrap();
    let study = gazelab::demo::seed(&store).await.unwrap();
    let video = gazelab::store::videos::list(&store.db, study)
        .await
        .unwrap()[0]
        .id;
    let folder = dir.path().join("asc");
    std::fs::create_dir(&folder).unwrap();
    let session = gazelab::eyelink::writer::example_session(2.0, 1000.0, 30.0);
    let asc = gazelab::eyelink::writer::write_asc(&session);
    // The demo already holds this session for C01; these are other runs.
    let text = String::from_utf8(asc).unwrap();
    std::fs::write(
        folder.join("C01.asc"),
        text.replace("VIDEO_START example", "VIDEO_START run 2"),
    )
    .unwrap();
    let text = text.replace("VIDEO_START example", "VIDEO_START other run");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut gz, text.as_bytes()).unwrap();
    std::fs::write(folder.join("a01.asc.gz"), gz.finish().unwrap()).unwrap();
    std::fs::write(folder.join("README.md"), "not eye data").unwrap();
    drop(store);

    let run = || {
        Command::new(BIN)
            .args([
                "import",
                "--study",
                &study.to_string(),
                "--video",
                &video.to_string(),
                "--data-dir",
            ])
            .arg(&data)
            .arg(&folder)
            .output()
            .unwrap()
    };
    let first = run();
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        first.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(
        stdout.contains("[1/2]") && stdout.contains("→ A01") && stdout.contains("→ C01"),
        "{stdout}"
    );
    assert!(stdout.contains("2 imported, 0 failed"));
    let again = run();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stdout).contains("already imported"));
}

/// `gazelab inspect --json` is an interface scripts depend on: its field names are checked.
#[test]
fn inspect_prints_the_documented_json_summary() {
    let path = crate::fixtures::fixture_path("eyelink/generated/right_500hz_two_blocks_crlf.asc");
    let file = path.to_str().unwrap().to_owned();
    let written = crate::fixtures::two_block_session();
    let out = Command::new(BIN)
        .args(["inspect", "--json", &file])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format"], "asc");
    assert!(v["tracker"].as_str().unwrap().contains("EyeLink 1000 Plus"));
    let blinks: usize = written.blocks.iter().map(|b| b.blinks.len()).sum();
    let samples: usize = written.blocks.iter().map(|b| b.samples()).sum();
    assert_eq!(
        (
            v["samples"].as_u64(),
            v["messages"].as_u64(),
            v["blinks"].as_u64()
        ),
        (
            Some(samples as u64),
            Some(written.messages.len() as u64),
            Some(blinks as u64)
        )
    );
    assert_eq!(
        v["display_coords"],
        serde_json::json!([0.0, 0.0, 1919.0, 1079.0])
    );
    let block = &v["blocks"][0];
    for key in [
        "start",
        "end",
        "eyes",
        "rate_hz",
        "samples",
        "missing",
        "fixations",
        "saccades",
        "blinks",
    ] {
        assert!(!block[key].is_null(), "blocks[0].{key}");
    }
    assert_eq!(block["eyes"], "R");
    let validation = &v["validation"][0];
    assert!(
        validation["eye"].is_string()
            && validation["avg_deg"].is_number()
            && validation["max_deg"].is_number()
    );

    let text = Command::new(BIN).args(["inspect", &file]).output().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("blocks:     2"));
    let bad = Command::new(BIN)
        .args(["inspect", "Cargo.toml"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr)
            .contains("line 1: cannot read a line starting with '[package]'")
    );
}

/// Runs `gazelab user …` over `data`; its standard output, or why it failed.
fn user_command(data: &std::path::Path, args: &[&str]) -> Result<String, String> {
    let out = Command::new(BIN)
        .arg("user")
        .args(args)
        .arg("--data-dir")
        .arg(data)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    if out.status.success() {
        Ok(String::from_utf8(out.stdout).unwrap())
    } else {
        Err(String::from_utf8(out.stderr).unwrap())
    }
}

#[tokio::test]
async fn the_shell_disables_demotes_resets_and_revokes_an_account() {
    use gazelab::account::{Password, Role};
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let store = gazelab::store::Store::open(&data).await.unwrap();
    let (root, _) = gazelab::admin::add_user(&store, "root@lab.example", Role::Admin, None)
        .await
        .unwrap();
    let (eve, _) = gazelab::admin::add_user(
        &store,
        "eve@lab.example",
        Role::Experimenter,
        Some(Password::new("the old password")),
    )
    .await
    .unwrap();
    gazelab::store::tokens::create(&store.db, eve.id, "robot")
        .await
        .unwrap();
    let disabled = || async {
        gazelab::store::users::is_disabled(&store.db, eve.id)
            .await
            .unwrap()
    };

    let said = user_command(&data, &["disable", "--email", "Eve@lab.example"]).unwrap();
    assert!(said.contains("disabled eve@lab.example"), "{said}");
    assert!(disabled().await);
    user_command(&data, &["enable", "--email", "eve@lab.example"]).unwrap();
    assert!(!disabled().await);

    user_command(
        &data,
        &["role", "--email", "eve@lab.example", "--role", "annotator"],
    )
    .unwrap();
    let role = gazelab::store::users::get(&store.db, eve.id)
        .await
        .unwrap()
        .role;
    assert_eq!(role, Role::Annotator);

    let said = user_command(&data, &["reset-password", "--email", "eve@lab.example"]).unwrap();
    let password = said
        .lines()
        .find_map(|l| l.strip_prefix("password: "))
        .expect("the new password is printed");
    let (_, hash) = gazelab::store::users::credentials(&store.db, "eve@lab.example")
        .await
        .unwrap()
        .unwrap();
    assert!(Password::new(password).verify(&hash));
    assert!(!Password::new("the old password").verify(&hash));

    let said = user_command(&data, &["revoke", "--email", "eve@lab.example"]).unwrap();
    assert!(said.contains("1 token(s) deleted"), "{said}");
    let tokens = gazelab::store::tokens::list(&store.db, eve.id)
        .await
        .unwrap();
    assert!(tokens.is_empty());

    // The last admin stays one; an unknown address is named.
    let refused = user_command(&data, &["disable", "--email", "root@lab.example"]).unwrap_err();
    assert!(refused.contains("last admin"), "{refused}");
    assert!(
        !gazelab::store::users::is_disabled(&store.db, root.id)
            .await
            .unwrap()
    );
    let refused = user_command(&data, &["revoke", "--email", "nobody@lab.example"]).unwrap_err();
    assert!(
        refused.contains("no account nobody@lab.example"),
        "{refused}"
    );
}

/// Every table's rows, by table.
async fn row_counts(store: &gazelab::store::Store) -> Vec<(String, i64)> {
    let mut counts = Vec::new();
    for table in store.db.tables().await.unwrap() {
        let n: i64 = gazelab::on_db!(&store.db, |e| sqlx::query_scalar(sqlx::AssertSqlSafe(
            format!("SELECT count(*) FROM {table}")
        ))
        .fetch_one(e)
        .await)
        .unwrap();
        counts.push((table, n));
    }
    counts
}

#[tokio::test]
async fn a_labs_sqlite_folder_moves_into_postgresql_with_every_row_and_keeps_working() {
    let Some(url) = crate::helpers::test_database().await else {
        eprintln!(
            "no GAZELAB_TEST_POSTGRES: the move into PostgreSQL runs in the suite's PostgreSQL run"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let sqlite = gazelab::store::Store::open(&data).await.unwrap();
    let study = gazelab::demo::seed(&sqlite).await.unwrap();
    let before = row_counts(&sqlite).await;
    let (recordings, participants) = (
        gazelab::store::recordings::list(&sqlite.db, study)
            .await
            .unwrap(),
        gazelab::store::participants::list(&sqlite.db, study)
            .await
            .unwrap(),
    );
    sqlite.db.close().await;
    assert!(
        before
            .iter()
            .any(|(t, n)| t == "gaze_frames" && *n > 10_000)
    );
    // A lab's files are older than a day: no start-up sweep may take them for leftovers
    // while the new database knows none of them yet.
    let then = std::time::SystemTime::now() - std::time::Duration::from_secs(3 * 86_400);
    for path in gazelab::backup::files_under(&data.join("blobs")) {
        std::fs::File::options()
            .write(true)
            .open(&path)
            .and_then(|f| f.set_modified(then))
            .unwrap();
    }
    let files = gazelab::backup::files_under(&data.join("blobs")).len();
    assert!(files >= 4, "{files} stored files");

    let out = Command::new(BIN)
        .args(["migrate-data", "--data-dir"])
        .arg(&data)
        .args(["--to", &url])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("every count checked"), "{stdout}");

    let moved = gazelab::store::Store::open_with(&data, Some(&url))
        .await
        .unwrap();
    assert_eq!(moved.db.engine(), gazelab::store::Engine::Postgres);
    assert_eq!(
        row_counts(&moved).await,
        before,
        "every table holds the same rows"
    );
    let listed = gazelab::store::recordings::list(&moved.db, study)
        .await
        .unwrap();
    assert_eq!(
        serde_json::to_value(&listed).unwrap(),
        serde_json::to_value(&recordings).unwrap(),
        "the recordings read back the same"
    );
    // New rows continue after the copied ids.
    let draft = gazelab::study::ParticipantDraft {
        code: "NEW1".into(),
        group: gazelab::study::Group::Adult,
        age_years: Some(30),
        sex: gazelab::study::Sex::Unknown,
        notes: String::new(),
    }
    .validate()
    .unwrap();
    let added = gazelab::store::participants::create(&moved.db, study, &draft)
        .await
        .unwrap();
    assert!(participants.iter().all(|p| p.id < added.id));

    // A second move is refused: the folder says where its database went.
    let again = Command::new(BIN)
        .args(["migrate-data", "--data-dir"])
        .arg(&data)
        .args(["--to", &url])
        .output()
        .unwrap();
    assert!(!again.status.success());
    let said = String::from_utf8_lossy(&again.stderr);
    assert!(said.contains("was moved to PostgreSQL"), "{said}");
    // The stale SQLite copy is not opened again by mistake, and every file is still there.
    let stale = gazelab::store::Store::open(&data).await.unwrap_err();
    assert!(stale.to_string().contains("--database-url"), "{stale}");
    assert_eq!(
        gazelab::backup::files_under(&data.join("blobs")).len(),
        files
    );
    // Into a database that holds rows already, nothing is moved.
    std::fs::remove_file(data.join(gazelab::store::MOVED)).unwrap();
    let full = gazelab::store::transfer::move_to_postgres(&data, &url, None)
        .await
        .unwrap_err();
    assert!(full.to_string().contains("already holds rows"), "{full}");
}

//! `gazelab backup` and `gazelab restore` on real processes: a backup taken while the
//! server trains and respondents arrive restores into a folder that serves the same work,
//! and a damaged archive restores nothing.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::Value;

use crate::abuse::Server;

const BIN: &str = env!("CARGO_BIN_EXE_gazelab");

/// Runs the binary; its standard output, or its standard error when it fails.
fn gazelab(args: &[&std::ffi::OsStr]) -> Result<String, String> {
    let out = Command::new(BIN).args(args).output().unwrap();
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

/// What a lab would compare: the studies, each video's scene, the study's gaze metrics.
async fn the_work(server: &Server, study: i64) -> Vec<Value> {
    let api = &server.api;
    let mut seen = vec![api.get("/api/v1/studies").await.1];
    let (_, videos) = api.get(&format!("/api/v1/studies/{study}/videos")).await;
    for v in videos.as_array().unwrap() {
        seen.push(
            api.get(&format!("/api/v1/videos/{}/scene", v["id"]))
                .await
                .1,
        );
    }
    seen.push(api.get(&format!("/api/v1/studies/{study}/metrics")).await.1);
    seen
}

#[tokio::test]
async fn a_backup_taken_under_load_restores_into_a_folder_that_serves_the_same_work() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let store = gazelab::store::Store::open(&data).await.unwrap();
    let study = gazelab::demo::seed(&store).await.unwrap();
    gazelab::demo::queue_first_model(&store, study)
        .await
        .unwrap();
    let admin = gazelab::store::users::find_by_email(&store.db, gazelab::demo::DEMO_EMAIL)
        .await
        .unwrap()
        .unwrap();
    let (_, token) = gazelab::store::tokens::create(&store.db, admin.id, "backup")
        .await
        .unwrap();
    store.db.close().await;
    let live = Server::spawn(&data, &token, &["--workers", "1"]).await;
    let study = study.0;

    // A training job running, and respondents arriving.
    let (_, jobs) = live.api.get(&format!("/api/v1/studies/{study}/jobs")).await;
    let job = jobs[0]["id"].as_i64().unwrap();
    let started = Instant::now();
    while live.api.get(&format!("/api/v1/jobs/{job}")).await.1["status"] != "running" {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the job never started"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (_, questionnaires) = live
        .api
        .get(&format!("/api/v1/studies/{study}/questionnaires"))
        .await;
    let slug = questionnaires[0]["slug"].as_str().unwrap().to_owned();
    let stop = Arc::new(AtomicBool::new(false));
    let arrived = Arc::new(AtomicUsize::new(0));
    let load = {
        let (stop, arrived, url) = (
            stop.clone(),
            arrived.clone(),
            format!("{}/q/{slug}/start", live.base),
        );
        tokio::spawn(async move {
            while !stop.load(Ordering::Relaxed) {
                let status = crate::helpers::browser_client()
                    .post(&url)
                    .send()
                    .await
                    .unwrap()
                    .status();
                assert_eq!(status, StatusCode::SEE_OTHER);
                arrived.fetch_add(1, Ordering::Relaxed);
            }
        })
    };
    tokio::time::sleep(Duration::from_millis(300)).await;
    let archive = dir.path().join("backup.zip");
    let said = gazelab(&[
        "backup".as_ref(),
        "--data-dir".as_ref(),
        data.as_os_str(),
        "--to".as_ref(),
        archive.as_os_str(),
    ])
    .expect("the backup succeeds");
    assert!(said.contains("backed up"), "{said}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    stop.store(true, Ordering::Relaxed);
    load.await.unwrap();
    assert!(
        arrived.load(Ordering::Relaxed) > 0,
        "respondents arrived meanwhile"
    );
    assert_eq!(
        live.api.get(&format!("/api/v1/jobs/{job}")).await.1["status"],
        "running",
        "the job trained on through the backup"
    );
    let accounts = live.api.text("/users").await;
    assert!(
        crate::helpers::between(&accounts, r#"<p id="last-backup">"#, "</p>")
            .contains("Last backup:"),
        "{accounts}"
    );

    // Restored into a new folder: whole, and serving the same work.
    let restored = dir.path().join("restored");
    let said = gazelab(&[
        "restore".as_ref(),
        archive.as_os_str(),
        "--data-dir".as_ref(),
        restored.as_os_str(),
    ])
    .expect("the restore succeeds");
    assert!(said.contains("every SHA-256 checked"), "{said}");
    crate::crash::check_folder(&restored, 0).await;
    let again = Server::spawn(&restored, &token, &[]).await;
    assert_eq!(the_work(&again, study).await, the_work(&live, study).await);
    let (_, results) = again
        .api
        .get(&format!(
            "/api/v1/questionnaires/{}/results",
            questionnaires[0]["id"]
        ))
        .await;
    assert!(results["n_complete"].as_i64().unwrap() >= 60, "{results}");
    // A restore never lands on a folder in use.
    let refused = gazelab(&[
        "restore".as_ref(),
        archive.as_os_str(),
        "--data-dir".as_ref(),
        restored.as_os_str(),
    ])
    .unwrap_err();
    assert!(refused.contains("not empty"), "{refused}");

    // One byte changed inside a stored file: refused, naming it, and nothing restored.
    let mut bytes = std::fs::read(&archive).unwrap();
    let video = std::fs::read(FIXTURE_STIMULUS).unwrap();
    let at = bytes
        .windows(64)
        .position(|w| w == &video[..64])
        .expect("the stimulus is stored in the archive");
    bytes[at + 1000] ^= 0xff;
    let damaged = dir.path().join("damaged.zip");
    std::fs::write(&damaged, bytes).unwrap();
    let into = dir.path().join("from-damaged");
    let refused = gazelab(&[
        "restore".as_ref(),
        damaged.as_os_str(),
        "--data-dir".as_ref(),
        into.as_os_str(),
    ])
    .unwrap_err();
    assert!(
        refused.contains("blobs/") && refused.contains("is damaged"),
        "{refused}"
    );
    assert!(!into.exists() && !into.with_extension("restoring").exists());
}

/// A video the demo stores: its bytes are looked for inside the archive.
const FIXTURE_STIMULUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/synth/animation.mp4");

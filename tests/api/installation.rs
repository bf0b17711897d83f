//! One installation on several processes: two `gazelab serve` and two `gazelab worker`
//! sharing one PostgreSQL database (and, until object storage lands, one data folder), as a
//! department runs it behind a proxy. Runs where the suite has a PostgreSQL cluster.

use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::json;

use crate::abuse::Server;
use crate::helpers::test_database;

fn worker(data: &std::path::Path, url: &str) -> tokio::process::Child {
    tokio::process::Command::new(env!("CARGO_BIN_EXE_gazelab"))
        .args(["worker", "--database-url", url, "--data-dir"])
        .arg(data)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .unwrap()
}

/// The worker (`worker-<pid>`) that holds the job now, if any.
async fn holder(store: &gazelab::store::Store, job: i64) -> Option<String> {
    gazelab::on_db!(&store.db, |e| sqlx::query_scalar(
        "SELECT lease_owner FROM jobs WHERE id = $1 AND status = 'running'"
    )
    .bind(job)
    .fetch_optional(e)
    .await)
    .unwrap()
    .flatten()
}

#[tokio::test]
async fn two_servers_and_two_workers_finish_a_grid_with_one_model_per_run_when_one_of_each_is_killed()
 {
    let Some(url) = test_database().await else {
        eprintln!(
            "no GAZELAB_TEST_POSTGRES: the several-process test runs in the suite's PostgreSQL run"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let store = gazelab::store::Store::open_with(&data, Some(&url))
        .await
        .unwrap();
    let (admin, _) = gazelab::admin::add_user(
        &store,
        "admin@lab.example",
        gazelab::account::Role::Admin,
        None,
    )
    .await
    .unwrap();
    let (_, token) = gazelab::store::tokens::create(&store.db, admin.id, "proxy")
        .await
        .unwrap();
    let study = gazelab::demo::seed(&store).await.unwrap().0;
    let flags = ["--database-url", url.as_str()];
    let first = Server::spawn(&data, &token, &flags).await;
    let second = Server::spawn(&data, &token, &flags).await;
    let (status, _) = first
        .api
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper"),
            json!({}),
        )
        .await;
    assert!(status.is_success(), "{status}");
    let mut workers = vec![worker(&data, &url), worker(&data, &url)];
    // The grid is queued through the second server; an idle worker hears of it at once.
    let id = crate::jobs::queue_small_grid(&second.api, study).await;
    let models_of = || async {
        gazelab::store::models::of_job(&store.db, gazelab::ids::JobId(id))
            .await
            .unwrap()
    };
    let started = Instant::now();
    let owner = loop {
        if let Some(owner) = holder(&store, id).await {
            break owner;
        }
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "no worker took the job"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    // Midway (two runs registered): the worker holding the job and the first server die.
    while models_of().await.len() < 2 {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no runs finished"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let pid: u32 = owner.trim_start_matches("worker-").parse().unwrap();
    let victim = workers
        .iter()
        .position(|w| w.id() == Some(pid))
        .expect("one of ours holds it");
    let mut dead = workers.remove(victim);
    dead.start_kill().unwrap();
    dead.wait().await.unwrap();
    let mut first = first;
    first.child.start_kill().unwrap();
    first.child.wait().await.unwrap();
    // The other worker takes the job up once the dead one's lease runs out (10 s).
    let done = loop {
        let (status, j) = second.api.get(&format!("/api/v1/jobs/{id}")).await;
        assert_eq!(status, StatusCode::OK);
        if !matches!(j["status"].as_str(), Some("queued" | "running")) {
            break j;
        }
        assert!(started.elapsed() < Duration::from_secs(600), "{j}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "taken up once, by the other worker: {done}"
    );
    let models = models_of().await;
    let mut runs: Vec<_> = models.iter().map(|m| m.run).collect();
    runs.sort();
    assert_eq!(
        runs,
        (0..8).map(Some).collect::<Vec<_>>(),
        "every run registered exactly once"
    );
    for m in &models {
        let (status, body) = second.api.get(&format!("/api/v1/models/{}", m.id)).await;
        assert_eq!(status, StatusCode::OK, "{body}");
        assert!(
            store.blobs.is_intact(&m.blob_sha256).unwrap(),
            "model {} whole",
            m.id
        );
    }
}

//! One installation on several processes: two `gazelab serve` and two `gazelab worker`
//! sharing one PostgreSQL database and one bucket, each with a data folder of its own, as a
//! department runs them on several machines behind a proxy (without the suite's S3 server,
//! they share one data folder instead). Runs where the suite has a PostgreSQL cluster.
//! While the grid trains, respondents answer a questionnaire through both servers (each
//! respondent's requests alternating between them, as a proxy without sticky sessions
//! sends them).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use serde_json::json;

use crate::abuse::Server;
use crate::helpers::test_database;

fn worker(data: &std::path::Path, flags: &[&str]) -> tokio::process::Child {
    tokio::process::Command::new(env!("CARGO_BIN_EXE_gazelab"))
        .args(["worker", "--data-dir"])
        .arg(data)
        .args(flags)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .unwrap()
}

/// The worker (`worker-<pid>-…`) that holds the job now, if any.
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

/// One respondent with age `age`: starts on one server and answers the demographics on the
/// other. True when the answer was acknowledged.
async fn respondent(start_at: String, answer_at: String, slug: String, age: i64) -> bool {
    let c = crate::helpers::browser_client();
    let Ok(started) = c.post(format!("{start_at}/q/{slug}/start")).send().await else {
        return false;
    };
    if started.status() != StatusCode::SEE_OTHER {
        return false;
    }
    c.post(format!("{answer_at}/q/{slug}/demographics"))
        .form(&[("age", age.to_string()), ("gender", "female".into())])
        .send()
        .await
        .is_ok_and(|r| r.status() == StatusCode::SEE_OTHER)
}

/// Respondents four at a time, alternating between the servers, until `stop`: the ages
/// whose answers were acknowledged.
fn questionnaire_load(
    bases: [String; 2],
    slug: String,
    stop: Arc<AtomicBool>,
) -> tokio::task::JoinHandle<Vec<i64>> {
    tokio::spawn(async move {
        let mut acknowledged = Vec::new();
        let mut age = 0;
        while !stop.load(Ordering::SeqCst) && age < 200 {
            let round: Vec<_> = (0..4)
                .map(|k| {
                    age += 1;
                    let (a, b) = (bases[k % 2].clone(), bases[(k + 1) % 2].clone());
                    let (slug, this) = (slug.clone(), age);
                    tokio::spawn(async move { respondent(a, b, slug, this).await.then_some(this) })
                })
                .collect();
            for r in round {
                acknowledged.extend(r.await.unwrap());
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        acknowledged
    })
}

#[tokio::test]
async fn two_servers_and_two_workers_keep_every_run_and_response_once_when_one_of_each_is_killed() {
    let Some(url) = test_database().await else {
        eprintln!(
            "no GAZELAB_TEST_POSTGRES: the several-process test runs in the suite's PostgreSQL run"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bucket = crate::helpers::test_bucket();
    // A data folder per process where the files are in the bucket, else one for all.
    let folder = |name: &str| match &bucket {
        Some(_) => dir.path().join(name),
        None => dir.path().join("data"),
    };
    let data = folder("test");
    let store = gazelab::store::Store::open_at(&data, Some(&url), bucket.as_deref())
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
    let mut flags = vec!["--database-url", url.as_str()];
    if let Some(bucket) = &bucket {
        flags.extend(["--object-store", bucket.as_str()]);
    }
    let first = Server::spawn(&folder("server-1"), &token, &flags).await;
    let second = Server::spawn(&folder("server-2"), &token, &flags).await;
    let (status, _) = first
        .api
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper"),
            json!({}),
        )
        .await;
    assert!(status.is_success(), "{status}");
    let video = first.api.fixture_video_in(study).await;
    let draft = json!({"title": "Two servers", "statements": [], "conditions": [
        {"name": "a", "label": "", "video_id": video}, {"name": "b", "label": "", "video_id": video}]});
    let (_, q) = first
        .api
        .post(&format!("/api/v1/studies/{study}/questionnaires"), draft)
        .await;
    let questionnaire = q["id"].as_i64().unwrap();
    let (_, q) = second
        .api
        .post(
            &format!("/api/v1/questionnaires/{questionnaire}/publish"),
            json!({}),
        )
        .await;
    let slug = q["slug"].as_str().unwrap().to_owned();
    let stop = Arc::new(AtomicBool::new(false));
    let load = questionnaire_load(
        [first.base.clone(), second.base.clone()],
        slug,
        stop.clone(),
    );
    let mut workers = vec![
        worker(&folder("worker-1"), &flags),
        worker(&folder("worker-2"), &flags),
    ];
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
    let pid: u32 = owner.split('-').nth(1).unwrap().parse().unwrap();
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
    // Respondents go on a while against one live server and one dead one.
    tokio::time::sleep(Duration::from_secs(2)).await;
    stop.store(true, Ordering::SeqCst);
    let acknowledged = load.await.unwrap();
    let ages: Vec<(i64, i64)> = gazelab::on_db!(&store.db, |e| sqlx::query_as(
        "SELECT age, count(*) FROM responses WHERE questionnaire_id = $1 AND age IS NOT NULL GROUP BY age",
    )
    .bind(questionnaire)
    .fetch_all(e)
    .await)
    .unwrap();
    assert!(acknowledged.len() >= 4, "{acknowledged:?}");
    assert!(
        ages.iter().all(|(_, n)| *n == 1),
        "an answer stored twice: {ages:?}"
    );
    for age in &acknowledged {
        assert!(
            ages.iter().any(|(a, _)| a == age),
            "acknowledged answer {age} lost: {ages:?}"
        );
    }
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
            store.blobs.is_intact(&m.blob_sha256).await.unwrap(),
            "model {} whole",
            m.id
        );
    }
    if bucket.is_some() {
        for name in ["server-1", "server-2", "worker-1", "worker-2"] {
            let blobs = dir.path().join(name).join("blobs");
            assert!(
                !blobs.exists() || std::fs::read_dir(&blobs).unwrap().next().is_none(),
                "{name} keeps no file of its own"
            );
        }
    }
}

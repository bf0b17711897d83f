//! Training jobs on the demo's synthetic study: queued through the API, run by the server's
//! worker on its own threads, followed by Server-Sent Events, cancelled, and taken up again
//! when their worker dies.

use std::time::{Duration, Instant};

use gazelab::store::jobs;
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{Api, TestApp, spawn_app_with};

/// A cross-validation small enough for a test: two folds, one window in `step`, `epochs`.
pub fn small(epochs: usize, step: usize) -> Value {
    json!({"architecture": "lstm", "max_epochs": epochs, "batch": 20, "patience": 10,
           "learning_rate": 0.001, "folds": 2, "window_step": step, "validation": "held_out",
           "validation_share": 0.15, "seed": 3})
}

/// Queues the small grid the crash and several-process tests train (L5, LSTM: 8 runs).
pub async fn queue_small_grid(api: &Api, study: i64) -> i64 {
    let (status, job) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs/grid"),
            json!({"sets": ["L5"], "architectures": ["lstm"], "config": small(1, 60)}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    job["id"].as_i64().unwrap()
}

pub async fn demo(workers: usize) -> (TestApp, Api, i64, i64) {
    let app = spawn_app_with(|c| c.workers = workers).await;
    let (study, api) = app.demo().await;
    let made = api
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper"),
            json!({}),
        )
        .await
        .1;
    let dataset = made[0]["id"].as_i64().unwrap();
    (app, api, study.0, dataset)
}

pub async fn wait_for(api: &Api, job: i64, done: impl Fn(&Value) -> bool) -> Value {
    let started = Instant::now();
    loop {
        let (_, j) = api.get(&format!("/api/v1/jobs/{job}")).await;
        if done(&j) {
            return j;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "job {job} stuck: {j}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

#[tokio::test]
async fn a_queued_job_trains_streams_its_progress_and_can_be_cancelled() {
    let (app, api, study, dataset) = demo(1).await;
    let (status, job) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": dataset, "config": small(2, 40)}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    let id = job["id"].as_i64().unwrap();
    // An estimate before it starts: the dataset's windows (one in 40 kept) at the
    // benchmark's throughput, as no job of the study has measured one yet.
    let estimate = &job["params"]["estimate"];
    assert!(estimate["windows"].as_u64().unwrap() > 500, "{estimate}");
    assert_eq!(estimate["windows_per_second"], 2200.0);

    // The event stream: the job as it changes, ending with its result.
    let mut response = api
        .request(reqwest::Method::GET, &format!("/api/v1/jobs/{id}/events"))
        .send()
        .await
        .unwrap();
    assert_eq!(response.headers()["content-type"], "text/event-stream");
    let (mut text, mut health_ms) = (String::new(), Vec::new());
    while let Some(chunk) = tokio::time::timeout(Duration::from_secs(120), response.chunk())
        .await
        .unwrap()
        .unwrap()
    {
        text.push_str(&String::from_utf8_lossy(&chunk));
        // The web answers while training runs on its own threads.
        let t = Instant::now();
        assert_eq!(
            reqwest::get(app.url("/healthz")).await.unwrap().status(),
            200
        );
        health_ms.push(t.elapsed().as_millis());
    }
    let events: Vec<Value> = text
        .lines()
        .filter_map(|l| l.strip_prefix("data:"))
        .map(|d| serde_json::from_str(d.trim()).unwrap())
        .collect();
    assert!(
        events
            .iter()
            .any(|e| e["status"] == "running" && e["progress"]["epoch"].is_number()),
        "{text}"
    );
    let last = events.last().unwrap();
    assert_eq!(last["status"], "succeeded", "{last}");
    let cv = &last["result"]["cv"];
    assert_eq!(cv["folds"].as_array().unwrap().len(), 2);
    // Held-out validation restores the best epoch by default, and every fold says how many
    // of each group it tested (the paper's first dataset: children only, 12 in 2 folds).
    assert_eq!(cv["config"]["restore_best"], true);
    for fold in cv["folds"].as_array().unwrap() {
        assert_eq!(fold["groups"], json!({"child": 6}), "{fold}");
    }
    assert!(
        cv["top_mean"][0].as_f64().unwrap() > 0.0 && cv["ceiling_mean"].as_f64().unwrap() > 0.0
    );
    assert!(
        health_ms.iter().all(|ms| *ms < 2_000),
        "requests during training: {health_ms:?} ms"
    );

    // Its page: accuracy against attempts, and the folds with ceiling and baseline.
    let page = api.text(&format!("/jobs/{id}")).await;
    assert!(
        page.contains(r#"class="boxplot attempts""#) && page.contains("lookup baseline"),
        "{page}"
    );
    assert_eq!(page.matches("<tr><td>").count(), 2, "one row per fold");
    assert!(
        page.contains("<td class=\"groups\">6 children</td>"),
        "{page}"
    );
    assert!(page.contains("weights restored"), "{page}");

    // Paper validation keeps the last epoch unless asked otherwise; a dataset whose folds
    // would leave one participant to train on and validate on is refused before queueing.
    let (status, three) = api
        .post(
            &format!("/api/v1/studies/{study}/datasets"),
            json!({"name": "three children", "spec": {"participants": ["C01", "C02", "C03"]}}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{three}");
    let (status, body) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": three["id"], "config": small(2, 40)}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert!(
        crate::helpers::message(&body)
            .contains("three children: with 3 participants and 2 folds a fold trains on 1"),
        "{body}"
    );
    let mut paper = small(2, 40);
    paper["validation"] = json!("paper");
    let (status, job) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": three["id"], "config": paper}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    assert_eq!(job["params"]["config"]["restore_best"], false, "{job}");
    api.post(&format!("/api/v1/jobs/{}/cancel", job["id"]), json!({}))
        .await;

    // A longer job, cancelled while it runs, stops within a couple of seconds.
    let id = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": dataset, "config": small(200, 5)}),
        )
        .await
        .1["id"]
        .as_i64()
        .unwrap();
    wait_for(&api, id, |j| j["progress"]["epoch"].is_number()).await;
    let asked = Instant::now();
    api.post(&format!("/api/v1/jobs/{id}/cancel"), json!({}))
        .await;
    let cancelled = wait_for(&api, id, |j| j["status"] != "running").await;
    assert_eq!(cancelled["status"], "cancelled");
    assert!(
        asked.elapsed() < Duration::from_secs(5),
        "took {:?}",
        asked.elapsed()
    );
    let (_, again) = api
        .post(&format!("/api/v1/jobs/{id}/retry"), json!({}))
        .await;
    assert_eq!(again["status"], "queued");
    api.post(&format!("/api/v1/jobs/{id}/cancel"), json!({}))
        .await;

    let (status, body) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": 999}),
        )
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    let (status, body) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": dataset, "preset": "overnight"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(body["error"]["field"], "preset");
    let page = api.text(&format!("/studies/{study}/jobs")).await;
    assert!(
        page.contains("top-1") && page.contains("lookup baseline"),
        "the page shows the results"
    );
    assert!(page.contains("at most about"), "and the estimates");
    // Said as what they are: made when queued, beside how long a finished job took.
    assert!(
        page.contains("estimated when queued:") && page.contains("; took "),
        "{page}"
    );
}

/// A worker that dies holding a job leaves its lease to run out; another worker takes the
/// job up again and finishes it. A queued job outlives a restart.
#[tokio::test]
async fn a_dead_workers_job_is_taken_up_again() {
    // No worker in the server: this test plays the workers itself.
    let (app, api, study, dataset) = demo(0).await;
    let params = json!({"dataset_id": dataset, "config": small(1, 60)});
    let admin = gazelab::store::users::find_by_email(&app.store.db, gazelab::demo::DEMO_EMAIL)
        .await
        .unwrap()
        .unwrap();
    let job = jobs::enqueue(
        &app.store.db,
        gazelab::ids::StudyId(study),
        jobs::JobKind::Train,
        &params,
        Some(admin.id),
    )
    .await
    .unwrap();
    // What a restarted server finds in the same data folder.
    let reopened = app.reopen().await;
    assert_eq!(
        jobs::get(&reopened.db, job.id).await.unwrap().status,
        jobs::JobStatus::Queued
    );
    // The "dead" worker claims with a lease that has already run out, and never beats.
    let taken = jobs::claim(&app.store.db, "dead-worker", -1)
        .await
        .unwrap()
        .unwrap();
    assert_eq!((taken.id, taken.attempts), (job.id, 1));
    // Another worker finds the run-out lease and trains the job to its end.
    let ran = gazelab::jobs::run_next(&app.store, "live-worker")
        .await
        .unwrap();
    assert_eq!(ran, Some(job.id));
    let (_, done) = api.get(&format!("/api/v1/jobs/{}", job.id)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "the dead worker's attempt and the live one's"
    );
    // Its page says the retry as a try, not as the top-k "attempts" of the accuracy plots.
    let page = api.text(&format!("/jobs/{}", job.id)).await;
    assert!(page.contains("try 2 of 3"), "{page}");
    // The dead worker, back, cannot overwrite the result.
    assert!(
        !jobs::finish(
            &app.store.db,
            job.id,
            "dead-worker",
            jobs::JobStatus::Failed,
            None,
            Some("late")
        )
        .await
        .unwrap()
    );
}

/// The paper's grid in one job: one run per dataset and model, each registering its model,
/// one results table. A grid whose worker dies resumes after its last finished run instead
/// of training those again.
#[tokio::test]
async fn a_grid_fills_one_results_table_and_resumes_after_its_last_finished_run() {
    let (app, api, study, _) = demo(0).await;
    let (status, job) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs/grid"),
            json!({"sets": ["L5"], "architectures": ["lstm"], "config": small(1, 60)}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    assert_eq!(job["kind"], "grid");
    let id = job["id"].as_i64().unwrap();
    assert_eq!(job["params"]["runs"].as_array().unwrap().len(), 8);
    assert!(job["params"]["estimate"]["seconds"].as_f64().unwrap() > 0.0);

    let worker = |name: &str| {
        tokio::spawn(gazelab::jobs::work(
            app.store.clone(),
            name.into(),
            tokio_util::sync::CancellationToken::new(),
        ))
    };
    let first = worker("first");
    let running = wait_for(&api, id, |j| j["progress"]["run"].as_u64() >= Some(3)).await;
    assert_eq!(running["progress"]["runs"], 8, "{running}");
    // The worker dies mid-grid: its finished runs' models are registered, the rest not.
    first.abort();
    let before = gazelab::store::models::of_job(&app.store.db, gazelab::ids::JobId(id))
        .await
        .unwrap();
    assert!((2..8).contains(&before.len()), "{} runs kept", before.len());

    let second = worker("second");
    let done = wait_for(&api, id, |j| {
        j["status"] == "succeeded" || j["status"] == "failed"
    })
    .await;
    second.abort();
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 2);
    let runs = done["result"]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 8);
    let after = gazelab::store::models::of_job(&app.store.db, gazelab::ids::JobId(id))
        .await
        .unwrap();
    assert_eq!(after.len(), 8, "one model per run, none trained twice");
    for (k, (run, model)) in runs.iter().zip(&after).enumerate() {
        assert_eq!(run["run"], k);
        assert_eq!(run["model_id"], model.id.0);
    }
    for kept in &before {
        assert!(
            after.iter().any(|m| m.id == kept.id),
            "model {} kept",
            kept.id.0
        );
    }

    // One results table, on the page and as CSV.
    let page = api.text(&format!("/jobs/{id}")).await;
    assert_eq!(page.matches(r#"<a href="/models/"#).count(), 8, "{page}");
    let csv = api.text(&format!("/api/v1/jobs/{id}/results.csv")).await;
    assert_eq!(csv.lines().count(), 9, "{csv}");
    assert!(csv.starts_with("dataset,label_set,model,model_id"), "{csv}");
}

/// Two workers split one grid: the job's worker and a helper train different runs at the
/// same time, each run under its own lease, and every run is registered exactly once.
#[tokio::test]
async fn two_workers_train_one_grids_runs_at_once() {
    let (app, api, study, _) = demo(0).await;
    let id = queue_small_grid(&api, study).await;
    let stop = tokio_util::sync::CancellationToken::new();
    for name in ["one", "two"] {
        tokio::spawn(gazelab::jobs::work(
            app.store.clone(),
            name.into(),
            stop.clone(),
        ));
    }
    let started = Instant::now();
    let together = loop {
        let held = jobs::held_runs(&app.store.db, gazelab::ids::JobId(id))
            .await
            .unwrap();
        let workers: std::collections::BTreeSet<&str> =
            held.iter().map(|(_, w)| w.as_str()).collect();
        if workers.len() == 2 {
            break held;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no two workers held runs of the grid at once: {held:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_ne!(
        together[0].0, together[1].0,
        "two runs, not one: {together:?}"
    );
    let done = wait_for(&api, id, |j| {
        j["status"] == "succeeded" || j["status"] == "failed"
    })
    .await;
    stop.cancel();
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 1, "the helper never took the job itself");
    let runs = done["result"]["runs"].as_array().unwrap();
    let models = gazelab::store::models::of_job(&app.store.db, gazelab::ids::JobId(id))
        .await
        .unwrap();
    assert_eq!(models.len(), 8, "one model per run, none trained twice");
    for (k, (run, model)) in runs.iter().zip(&models).enumerate() {
        assert_eq!(run["run"], k);
        assert_eq!(run["model_id"], model.id.0);
    }
}

//! The job runner. Workers claim jobs from the database (`store::jobs`), run them on their
//! own threads so the web stays responsive, renew their lease every second with the latest
//! progress, and stop within a second or two of a cancel. A worker that dies leaves its
//! lease to run out, and another worker takes the job up again. Workers run inside
//! `gazelab serve` and as `gazelab worker` processes against the same data folder.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::ids::DatasetId;
use crate::learn::train::{self, Progress, TrainConfig, TrainError};
use crate::store::{Store, datasets, jobs};

/// How long a claim lasts without a heartbeat.
pub const LEASE_MS: i64 = 10_000;
const HEARTBEAT: Duration = Duration::from_secs(1);
const IDLE: Duration = Duration::from_millis(500);

/// What a training job runs: a dataset of the job's study and a configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TrainParams {
    pub dataset_id: DatasetId,
    pub config: TrainConfig,
    /// How long it should take at most, estimated when it was queued.
    #[serde(default)]
    pub estimate: Option<Estimate>,
}

/// The longest a run can take (every fold running all its epochs; early stopping ends most
/// sooner), from the dataset's size and a measured throughput.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Estimate {
    /// Windows the configuration keeps.
    pub windows: usize,
    pub windows_per_second: f64,
    pub seconds: f64,
}

/// Training throughput when no job has measured one yet: `benches/train.rs` at batch 20 on
/// the developer machine (release build, one thread).
pub fn default_throughput(architecture: crate::learn::model::Architecture) -> f64 {
    match architecture {
        crate::learn::model::Architecture::Lstm => 940.0,
        crate::learn::model::Architecture::Transformer => 630.0,
    }
}

impl Estimate {
    pub fn of(windows: usize, config: &TrainConfig, windows_per_second: f64) -> Estimate {
        // Each fold trains on about (folds − 1) / folds of the windows, every epoch.
        let per_fold = windows as f64 * (config.folds as f64 - 1.0) / config.folds as f64;
        let seconds =
            per_fold * (config.max_epochs * config.folds) as f64 / windows_per_second.max(1.0);
        Estimate {
            windows,
            windows_per_second,
            seconds,
        }
    }
}

/// Claims and runs jobs until `stop` is set.
pub async fn work(store: Store, name: String, stop: Arc<AtomicBool>) {
    while !stop.load(Ordering::Relaxed) {
        match jobs::claim(&store.db, &name, LEASE_MS).await {
            Ok(Some(job)) => run(&store, &name, job).await,
            Ok(None) => tokio::time::sleep(IDLE).await,
            Err(e) => {
                tracing::warn!("worker {name}: cannot claim a job: {e}");
                tokio::time::sleep(IDLE * 4).await;
            }
        }
    }
}

async fn run(store: &Store, worker: &str, job: jobs::Job) {
    tracing::info!(
        "worker {worker}: job {} ({}), attempt {}",
        job.id,
        job.kind,
        job.attempts
    );
    let outcome = train_job(store, worker, &job).await;
    let (status, result, error) = match outcome {
        Ok(result) => ("succeeded", Some(result), None),
        Err(TrainError::Cancelled) => ("cancelled", None, Some("cancelled".to_owned())),
        Err(e) => ("failed", None, Some(e.to_string())),
    };
    if let Err(e) = jobs::finish(
        &store.db,
        job.id,
        worker,
        status,
        result.as_ref(),
        error.as_deref(),
    )
    .await
    {
        tracing::warn!("worker {worker}: job {} could not be finished: {e}", job.id);
    }
}

async fn train_job(
    store: &Store,
    worker: &str,
    job: &jobs::Job,
) -> Result<serde_json::Value, TrainError> {
    let params: TrainParams = serde_json::from_value(job.params.0.clone())
        .map_err(|e| TrainError::Invalid(format!("the job's parameters: {e}")))?;
    let dataset = datasets::get(&store.db, job.study_id, params.dataset_id)
        .await
        .map_err(|e| TrainError::Invalid(format!("dataset {}: {e}", params.dataset_id)))?;
    let samples = crate::analysis::dataset_samples(store, job.study_id, &dataset.spec)
        .await
        .map_err(|e| TrainError::Invalid(e.to_string()))?;
    let labels = dataset.spec.set.count();
    let cancel = Arc::new(AtomicBool::new(false));
    let latest: Arc<Mutex<Option<Progress>>> = Arc::default();
    let (c, l) = (cancel.clone(), latest.clone());
    let config = params.config.clone();
    let mut handle = tokio::task::spawn_blocking(move || {
        train::cross_validate(&samples, labels, &config, &c, &mut |p| {
            *l.lock().expect("not poisoned") = Some(p.clone());
            true
        })
    });
    loop {
        tokio::select! {
            done = &mut handle => {
                let result = done.map_err(|e| TrainError::Invalid(format!("the training thread: {e}")))??;
                return Ok(serde_json::json!({"dataset": dataset.name, "cv": result}));
            }
            _ = tokio::time::sleep(HEARTBEAT) => {
                let progress = latest.lock().expect("not poisoned").clone();
                let progress = progress.map(|p| serde_json::to_value(p).expect("progress serialises"));
                match jobs::heartbeat(&store.db, job.id, worker, LEASE_MS, progress.as_ref()).await {
                    Ok(Some(true)) => cancel.store(true, Ordering::Relaxed),
                    // Someone else holds the job now: stop, without writing its result.
                    Ok(None) => cancel.store(true, Ordering::Relaxed),
                    Ok(Some(false)) => {}
                    Err(e) => tracing::warn!("worker {worker}: heartbeat of job {}: {e}", job.id),
                }
            }
        }
    }
}

/// Starts `count` workers inside the server process.
pub fn spawn(store: &Store, count: usize, stop: &Arc<AtomicBool>) {
    for i in 0..count {
        let name = format!("serve-{}-{i}", std::process::id());
        tokio::spawn(work(store.clone(), name, stop.clone()));
    }
}

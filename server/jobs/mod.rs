//! The job runner. Workers claim jobs from the database (`store::jobs`), run them on their
//! own threads so the web stays responsive, renew their lease every second with the latest
//! progress, and stop within a second or two of a cancel. A worker that dies leaves its
//! lease to run out, and another worker takes the job up again. Workers run inside
//! `gazelab serve` and as `gazelab worker` processes against the same database.
//!
//! A grid's runs are claimed one by one, each under a lease of its own (`run_claims`): the
//! job's worker trains the runs no one holds, and a worker with no job of its own helps a
//! running grid with one of its free runs, so N workers train a grid about N times faster.
//! The job's worker waits for the runs others hold, and finishes the job once every run is
//! registered as a model; the models' (job, run) key keeps each run registered once.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::gaze::labels::LabelSet;
use tokio_util::sync::CancellationToken;

use crate::ids::{DatasetId, JobId, ModelId, StudyId};
use crate::learn::model::Architecture;
use crate::learn::network::{self, Network};
use crate::learn::train::{self, CvResult, Progress, TrainConfig, TrainError};
use crate::store::jobs::JobStatus;
use crate::store::{Store, StoreResult, datasets, jobs, models};

/// How long a claim lasts without a heartbeat.
pub const LEASE_MS: i64 = 10_000;
const HEARTBEAT: Duration = Duration::from_secs(1);
const IDLE: Duration = Duration::from_millis(500);

/// One training run: a dataset of the job's study and a configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Run {
    pub dataset_id: DatasetId,
    pub config: TrainConfig,
}

/// What a job runs: one run (kind `train`) or many (kind `grid`, the paper's grid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TrainParams {
    /// A `train` job's run, kept flat for the API.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset_id: Option<DatasetId>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<TrainConfig>,
    /// A `grid` job's runs, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub runs: Vec<Run>,
    /// How long it should take at most, estimated when it was queued.
    #[serde(default)]
    pub estimate: Option<Estimate>,
}

impl TrainParams {
    pub fn single(run: Run, estimate: Option<Estimate>) -> TrainParams {
        TrainParams {
            dataset_id: Some(run.dataset_id),
            config: Some(run.config),
            runs: Vec::new(),
            estimate,
        }
    }

    pub fn grid(runs: Vec<Run>, estimate: Option<Estimate>) -> TrainParams {
        TrainParams {
            dataset_id: None,
            config: None,
            runs,
            estimate,
        }
    }

    /// Every run, the single one included.
    pub fn all_runs(&self) -> Vec<Run> {
        match (self.dataset_id, &self.config) {
            (Some(dataset_id), Some(config)) => vec![Run {
                dataset_id,
                config: config.clone(),
            }],
            _ => self.runs.clone(),
        }
    }
}

/// A job's progress: which run, and where its training is.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct JobProgress {
    pub run: usize,
    pub runs: usize,
    /// The run's dataset and model.
    pub name: String,
    #[serde(flatten)]
    pub training: Progress,
}

/// What a run left: its model in the registry and its cross-validation figures.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct RunResult {
    pub run: usize,
    pub dataset_id: DatasetId,
    pub dataset: String,
    pub label_set: LabelSet,
    pub model_id: ModelId,
    pub cv: CvResult,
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
pub fn default_throughput(architecture: Architecture) -> f64 {
    match architecture {
        Architecture::Lstm => 2200.0,
        Architecture::Transformer => 1600.0,
    }
}

impl Estimate {
    pub fn of(windows: usize, config: &TrainConfig, windows_per_second: f64) -> Estimate {
        // Each fold trains on about (folds − 1) / folds of the windows, every epoch.
        let per_fold = windows as f64 * (config.folds as f64 - 1.0) / config.folds as f64;
        // … and then the network on everybody, on all of them.
        let seconds = (per_fold * config.folds as f64 + windows as f64) * config.max_epochs as f64
            / windows_per_second.max(1.0);
        Estimate {
            windows,
            windows_per_second,
            seconds,
        }
    }
}

/// The run-time estimate of `runs` on the study: their windows, and the throughput the
/// study's last finished run of each architecture measured (the benchmark's before any).
/// A run its dataset's participants cannot cross-validate is refused here, at queue time.
pub async fn estimate(
    store: &Store,
    study: StudyId,
    runs: &[Run],
) -> Result<Estimate, crate::app::AppError> {
    let (mut specs, mut names) = (Vec::with_capacity(runs.len()), Vec::new());
    for run in runs {
        let dataset = datasets::get(&store.db, study, run.dataset_id).await?;
        specs.push(dataset.spec);
        names.push(dataset.name);
    }
    let pairs: Vec<(&crate::learn::DatasetSpec, usize)> = specs
        .iter()
        .zip(runs)
        .map(|(spec, run)| (spec, run.config.window_step))
        .collect();
    let sizes = crate::app::datasets::dataset_sizes(store, study, &pairs).await?;
    for ((name, run), size) in names.iter().zip(runs).zip(&sizes) {
        train::check_people(&run.config, &size.people)
            .map_err(|why| crate::study::Invalid::new("dataset", format!("{name}: {why}")))?;
    }
    let counts = sizes.iter().map(|s| s.windows);
    let finished = jobs::list(&store.db, study).await?;
    let measured = |architecture: Architecture| {
        finished
            .iter()
            .filter(|j| j.status == JobStatus::Succeeded)
            .filter_map(|j| {
                let runs: Vec<RunResult> =
                    serde_json::from_value(j.result.as_ref()?.0["runs"].clone()).ok()?;
                runs.iter()
                    .find(|r| r.cv.config.architecture == architecture)
                    .map(|r| r.cv.windows_per_second)
            })
            .next()
            .unwrap_or_else(|| default_throughput(architecture))
    };
    let (mut windows, mut seconds, mut passes) = (0, 0.0, 0.0);
    for (run, count) in runs.iter().zip(counts) {
        let e = Estimate::of(count, &run.config, measured(run.config.architecture));
        windows += e.windows;
        seconds += e.seconds;
        passes += e.seconds * e.windows_per_second;
    }
    Ok(Estimate {
        windows,
        // Over several runs, the throughput their window passes average to.
        windows_per_second: passes / seconds.max(1e-9),
        seconds,
    })
}

/// Claims the oldest claimable job and runs it to its end (succeeded, failed or
/// cancelled): its id, or none when no job was waiting. What the worker loop does once, and
/// what a test or `gazelab train` calls to train a queued job here and now.
pub async fn run_next(store: &Store, worker: &str) -> StoreResult<Option<JobId>> {
    let Some(job) = jobs::claim(&store.db, worker, LEASE_MS).await? else {
        return Ok(None);
    };
    let id = job.id;
    run(store, worker, job).await;
    Ok(Some(id))
}

/// Claims and runs jobs until `stop` is cancelled. A job that has started is run to its end
/// (a process that must stop sooner is killed, and the job's lease runs out for another
/// worker); an idle worker stops at once.
pub async fn work(store: Store, name: String, stop: CancellationToken) {
    let mut wakeup = store.db.wakeup().await;
    while !stop.is_cancelled() {
        let next = match run_next(&store, &name).await {
            Ok(None) => help_next(&store, &name).await,
            claimed => claimed,
        };
        let idle = match next {
            Ok(Some(_)) => continue,
            Ok(None) => IDLE,
            Err(e) => {
                tracing::warn!("worker {name}: cannot claim a job: {e}");
                IDLE * 4
            }
        };
        tokio::select! {
            () = stop.cancelled() => break,
            () = wakeup.wait(idle) => {}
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
        Ok(result) => (JobStatus::Succeeded, Some(result), None),
        Err(JobError::Train(TrainError::Cancelled)) => {
            (JobStatus::Cancelled, None, Some("cancelled".to_owned()))
        }
        Err(e) => (JobStatus::Failed, None, Some(e.to_string())),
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
) -> Result<serde_json::Value, JobError> {
    let params: TrainParams = serde_json::from_value(job.params.0.clone())
        .map_err(|e| JobError::Params(e.to_string()))?;
    let runs = params.all_runs();
    // Each pass trains the first run no one holds; runs other workers hold are waited for
    // (and taken over if their lease runs out). A resumed job keeps every registered run.
    let results = loop {
        let done = registered_runs(store, job.id).await?;
        if done.len() == runs.len() {
            break done.into_values().collect::<Vec<_>>();
        }
        let mut free = None;
        for index in (0..runs.len()).filter(|i| !done.contains_key(i)) {
            if jobs::claim_run(&store.db, job.id, index as i64, worker, LEASE_MS).await? {
                free = Some(index);
                break;
            }
        }
        match free {
            Some(index) => {
                let holder = Holder { worker, lead: true };
                if let Err(e) =
                    train_run(store, holder, job, (index, runs.len()), &runs[index]).await
                {
                    // A run another worker took over (this worker's claim ran out) or
                    // registered first is theirs: the job goes on, unless it was cancelled or
                    // is no longer this worker's.
                    let ours = jobs::heartbeat(&store.db, job.id, worker, LEASE_MS, None).await?
                        == Some(false);
                    if !(ours && no_failure(store, job.id, index, &e).await?) {
                        return Err(e);
                    }
                }
            }
            None => {
                tokio::time::sleep(HEARTBEAT).await;
                match jobs::heartbeat(&store.db, job.id, worker, LEASE_MS, None).await? {
                    Some(false) => {}
                    Some(true) | None => return Err(TrainError::Cancelled.into()),
                }
            }
        }
    };
    let mut out = serde_json::json!({ "runs": results });
    if let [only] = &results[..] {
        out["dataset"] = only.dataset.clone().into();
        out["cv"] = serde_json::to_value(&only.cv).expect("serialises");
        out["model_id"] = only.model_id.0.into();
    }
    Ok(out)
}

/// Whether a run's error leaves its job unharmed: the run was cancelled (with its job, or
/// its claim taken over), or a worker that took it over has registered it meanwhile, so
/// nothing is lost.
async fn no_failure(store: &Store, job: JobId, index: usize, e: &JobError) -> StoreResult<bool> {
    Ok(matches!(e, JobError::Train(TrainError::Cancelled))
        || registered_runs(store, job).await?.contains_key(&index))
}

/// The runs of a job registered as models so far, by run index, each with its model's id.
async fn registered_runs(
    store: &Store,
    job: JobId,
) -> StoreResult<std::collections::BTreeMap<usize, RunResult>> {
    Ok(models::of_job(&store.db, job)
        .await?
        .into_iter()
        .filter_map(|m| {
            let mut r: RunResult = serde_json::from_value(m.result.as_ref()?.0.clone()).ok()?;
            r.model_id = m.id;
            Some((usize::try_from(m.run?).ok()?, r))
        })
        .collect())
}

/// Helps a running grid: trains one run of it no worker holds. Its id, or none when no
/// grid had a free run. A run that cannot be trained fails the whole job, as it would
/// have in the job's own worker.
pub async fn help_next(store: &Store, worker: &str) -> StoreResult<Option<JobId>> {
    for job in jobs::helpable(&store.db).await? {
        let Ok(params) = serde_json::from_value::<TrainParams>(job.params.0.clone()) else {
            continue;
        };
        let runs = params.all_runs();
        let done = registered_runs(store, job.id).await?;
        for index in (0..runs.len()).filter(|i| !done.contains_key(i)) {
            if !jobs::claim_run(&store.db, job.id, index as i64, worker, LEASE_MS).await? {
                continue;
            }
            tracing::info!(
                "worker {worker}: helps job {} with run {}",
                job.id,
                index + 1
            );
            let holder = Holder {
                worker,
                lead: false,
            };
            match train_run(store, holder, &job, (index, runs.len()), &runs[index]).await {
                Ok(_) => {}
                Err(e) if no_failure(store, job.id, index, &e).await? => {}
                Err(e) => {
                    jobs::fail_running(&store.db, job.id, &format!("run {}: {e}", index + 1))
                        .await?;
                }
            }
            return Ok(Some(job.id));
        }
    }
    Ok(None)
}

/// Who trains a run: the job's own worker (which also renews the job's lease and reports
/// its progress) or a worker helping it (which renews only the run's).
#[derive(Clone, Copy)]
struct Holder<'a> {
    worker: &'a str,
    lead: bool,
}

/// Why a job did not succeed: training's own reasons, or what the runner could not read
/// or write, kept apart so a database failure is never reported as bad input.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error("the job's parameters: {0}")]
    Params(String),
    #[error("the study's data: {0}")]
    Store(#[from] crate::store::StoreError),
    #[error(transparent)]
    App(#[from] crate::app::AppError),
    #[error("the training thread: {0}")]
    Thread(String),
}

/// Trains one run on its own thread, heartbeating, and registers its model.
async fn train_run(
    store: &Store,
    Holder { worker, lead }: Holder<'_>,
    job: &jobs::Job,
    (index, count): (usize, usize),
    run: &Run,
) -> Result<RunResult, JobError> {
    let cancel = Arc::new(AtomicBool::new(false));
    let latest: Arc<Mutex<Option<JobProgress>>> = Arc::default();
    // From the claim until the model commits: loading the samples and storing the weights
    // may take longer than a lease.
    let _beat = Beat::start(store, worker, lead, job.id, index, &latest, &cancel);
    let dataset = datasets::get(&store.db, job.study_id, run.dataset_id)
        .await
        .map_err(|e| match e {
            crate::store::StoreError::NotFound => {
                JobError::Params(format!("dataset {} no longer exists", run.dataset_id))
            }
            other => other.into(),
        })?;
    let samples = crate::app::datasets::dataset_samples(store, job.study_id, &dataset.spec).await?;
    let set = dataset.spec.set;
    let name = format!("{} · {}", dataset.name, run.config.architecture.title());
    let (c, l, shown) = (cancel.clone(), latest.clone(), name.clone());
    let config = run.config.clone();
    let handle = tokio::task::spawn_blocking(move || {
        // Alone, the training takes the idle cores; beside another it shares them.
        let _cores = crate::learn::cpu::Training::start();
        let trained = train::cross_validate(&samples, set.count(), &config, &c, &mut |p| {
            *l.lock().expect("not poisoned") = Some(JobProgress {
                run: index + 1,
                runs: count,
                name: shown.clone(),
                training: p.clone(),
            });
            true
        })?;
        let named: Vec<(String, &Network)> = network::names(trained.folds.len())
            .into_iter()
            .zip(trained.folds.iter().chain([&trained.everyone]))
            .collect();
        let bytes = network::save(&named)?;
        Ok::<_, TrainError>((trained.result, bytes))
    });
    let (cv, weights) = handle
        .await
        .map_err(|e| JobError::Thread(e.to_string()))??;
    // The model's id is its row's; the stored copy of the result leaves it out.
    let mut result = RunResult {
        run: index,
        dataset_id: dataset.id,
        dataset: dataset.name.clone(),
        label_set: set,
        model_id: ModelId(0),
        cv,
    };
    let new = models::NewModel {
        study: job.study_id,
        name: format!("{name} (job {})", job.id),
        source: models::ModelSource::Trained,
        architecture: Some(run.config.architecture),
        label_set: set,
        job: Some((job.id, index as i64)),
        dataset: Some(dataset.id),
        config: Some(serde_json::to_value(&run.config).expect("serialises")),
        result: Some(serde_json::to_value(&result).expect("serialises")),
        spec: Some(serde_json::to_value(&dataset.spec).expect("serialises")),
        folds: result.cv.folds.len() as i64,
        by: None,
    };
    let model = models::create(store, &new, &weights).await?;
    result.model_id = model.id;
    Ok(result)
}

/// Renews a run's claim every second (and, for the job's own worker, the job's lease with
/// the latest progress) until dropped; sets `cancel` when a cancel is asked for, when the run
/// or the job is no longer this worker's, or when no renewal has landed for a whole lease
/// (another worker may hold it by then).
struct Beat(tokio::task::JoinHandle<()>);

impl Beat {
    fn start(
        store: &Store,
        worker: &str,
        lead: bool,
        job: JobId,
        index: usize,
        latest: &Arc<Mutex<Option<JobProgress>>>,
        cancel: &Arc<AtomicBool>,
    ) -> Beat {
        let (store, worker) = (store.clone(), worker.to_owned());
        let (latest, cancel) = (latest.clone(), cancel.clone());
        Beat(tokio::spawn(async move {
            let mut landed = std::time::Instant::now();
            loop {
                tokio::time::sleep(HEARTBEAT).await;
                let progress = latest
                    .lock()
                    .expect("not poisoned")
                    .as_ref()
                    .map(|p| serde_json::to_value(p).expect("progress serialises"));
                let run =
                    jobs::heartbeat_run(&store.db, job, index as i64, &worker, LEASE_MS).await;
                let held = match (run, lead) {
                    (Ok(Some(false)), true) => {
                        jobs::heartbeat(&store.db, job, &worker, LEASE_MS, progress.as_ref()).await
                    }
                    (run, _) => run,
                };
                match held {
                    Ok(Some(false)) => landed = std::time::Instant::now(),
                    // Cancelled; or someone else holds the run or the job now, or it ended:
                    // stop, without writing a result.
                    Ok(Some(true) | None) => cancel.store(true, Ordering::Relaxed),
                    Err(e) => {
                        tracing::warn!("worker {worker}: heartbeat of job {job}: {e}");
                        if landed.elapsed() > Duration::from_millis(LEASE_MS as u64) {
                            cancel.store(true, Ordering::Relaxed);
                        }
                    }
                }
            }
        }))
    }
}

impl Drop for Beat {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// A grid's (or a run's) results table: one row per run, with the conventions the
/// figures follow (folds, validation, which epoch's weights, the SD's denominator).
pub fn results_csv(runs: &[RunResult]) -> Vec<u8> {
    let header = [
        "dataset",
        "label_set",
        "model",
        "model_id",
        "windows",
        "top1_mean",
        "top1_sd",
        "top2_mean",
        "top2_sd",
        "top3_mean",
        "top3_sd",
        "ceiling",
        "lookup_baseline",
        "folds",
        "validation",
        "weights_kept",
        "sd_convention",
    ]
    .map(String::from)
    .to_vec();
    let records = runs.iter().map(|r| {
        let c = &r.cv;
        let mut row = vec![
            r.dataset.clone(),
            r.label_set.name().to_owned(),
            c.config.architecture.slug().to_owned(),
            r.model_id.to_string(),
            c.windows.to_string(),
        ];
        for k in 0..3 {
            row.push(format!("{:.4}", c.top_mean[k]));
            row.push(format!("{:.4}", c.top_sd[k]));
        }
        row.push(format!("{:.4}", c.ceiling_mean));
        row.push(format!("{:.4}", c.baseline_mean));
        row.push(format!(
            "{} by participant, stratified by group",
            c.config.folds
        ));
        row.push(
            match c.config.validation {
                crate::learn::train::Validation::Paper => "test fold (paper mode)",
                crate::learn::train::Validation::HeldOut => "held-out training participants",
            }
            .to_owned(),
        );
        row.push(
            if c.config.restore_best {
                "best epoch"
            } else {
                "last epoch"
            }
            .to_owned(),
        );
        row.push("SD over folds (n - 1)".to_owned());
        row
    });
    crate::sheet::csv_bytes(header, records)
}

/// A worker's name, which every claim and heartbeat is checked against: `kind`, the
/// process id (what an operator finds in `ps`), then the host and a random part, since
/// processes on other machines (or in containers, each PID 1) share process ids.
pub fn worker_name(kind: &str, index: usize) -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let mut random = [0u8; 4];
    let _ = getrandom::fill(&mut random);
    let random: String = random.iter().map(|b| format!("{b:02x}")).collect();
    format!(
        "{kind}-{}-{index}-{}-{random}",
        std::process::id(),
        host.trim()
    )
}

/// Starts `count` workers inside the server process.
pub fn spawn(store: &Store, count: usize, stop: &CancellationToken) {
    for i in 0..count {
        let name = worker_name("serve", i);
        tokio::spawn(work(store.clone(), name, stop.clone()));
    }
}

//! Training jobs: start one (a dataset, a model, a preset), follow it live by Server-Sent
//! Events, cancel or retry it; the study's jobs page shows the queue with progress bars.

use std::convert::Infallible;
use std::time::Duration;

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Credential, Manage, StudyAccess};
use super::error::HttpResult;
use super::extract::{Form, Json};
use super::render::{PageCtx, redirect};
use crate::app::training::{self, NewRun, Protocol};
use crate::gaze::labels::LabelSet;
use crate::ids::{DatasetId, JobId};
use crate::jobs::{RunResult, TrainParams};
use crate::learn::model::Architecture;
use crate::learn::train::TrainConfig;
use crate::store::datasets::{self, Dataset};
use crate::store::jobs::{self, Job};
use crate::store::studies::Study;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(grid_api))
        .routes(routes!(grid_page))
        .routes(routes!(get_api))
        .routes(routes!(events_api))
        .routes(routes!(cancel_api))
        .routes(routes!(retry_api))
        .routes(routes!(list_page, create_page))
        .routes(routes!(cancel_page))
        .routes(routes!(retry_page))
        .routes(routes!(show_page))
        .routes(routes!(results_csv))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
struct NewJob {
    dataset_id: DatasetId,
    /// `lstm` or `transformer`; wins over the `config`'s. Default: the `config`'s, else `lstm`.
    #[serde(default)]
    architecture: Option<Architecture>,
    /// `quick` (default: every 10th window, at most 10 epochs) or `paper`.
    #[serde(default)]
    preset: Option<String>,
    /// Replaces the preset's settings wholesale when given (fields left out: the paper
    /// preset's; `restore_best` left out: the validation mode's default).
    #[serde(default)]
    #[schema(value_type = Option<TrainConfig>)]
    config: Option<serde_json::Value>,
}

impl NewJob {
    fn parse(self) -> HttpResult<NewRun> {
        Ok(NewRun {
            dataset: self.dataset_id,
            architecture: self.architecture,
            protocol: protocol(self.preset, self.config)?,
        })
    }
}

/// Settings of one's own win over a preset (default `quick`).
fn protocol(preset: Option<String>, config: Option<serde_json::Value>) -> HttpResult<Protocol> {
    Ok(match config {
        Some(c) => {
            Protocol::Custom(TrainConfig::from_json(c).map_err(|e| Invalid::new("config", e))?)
        }
        None => Protocol::Preset(preset.unwrap_or_else(|| "quick".into())),
    })
}

async fn start(state: &AppState, access: &StudyAccess<Manage>, new: NewJob) -> HttpResult<Job> {
    let new = new.parse()?;
    Ok(training::queue_run(&state.store, access.study.id, Some(access.user.id), new).await?)
}

/// What the paper's grid runs: both models on the paper's eight datasets under each label set.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
struct NewGrid {
    /// `quick` (default) or `paper`.
    #[serde(default)]
    preset: Option<String>,
    /// Both by default.
    #[serde(default)]
    architectures: Option<Vec<Architecture>>,
    /// `L5` and `L13` by default.
    #[serde(default)]
    sets: Option<Vec<String>>,
    /// A protocol of one's own instead of a preset, for every run (its architecture is
    /// each run's; `restore_best` left out: the validation mode's default).
    #[serde(default)]
    #[schema(value_type = Option<TrainConfig>)]
    config: Option<serde_json::Value>,
}

impl NewGrid {
    fn parse(self) -> HttpResult<training::NewGrid> {
        let all = training::NewGrid::default();
        Ok(training::NewGrid {
            architectures: self.architectures.unwrap_or(all.architectures),
            sets: match self.sets {
                Some(names) => names
                    .iter()
                    .map(|n| LabelSet::parse(n))
                    .collect::<Result<Vec<_>, _>>()?,
                None => all.sets,
            },
            protocol: protocol(self.preset, self.config)?,
        })
    }
}

async fn start_grid(
    state: &AppState,
    access: &StudyAccess<Manage>,
    new: NewGrid,
) -> HttpResult<Job> {
    let new = new.parse()?;
    Ok(training::queue_grid(&state.store, access.study.id, Some(access.user.id), new).await?)
}

/// Queues the paper's grid in one job: the eight datasets × L5 and L13 × LSTM and
/// Transformer (32 runs), each registering its model; one results table at the end.
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/jobs/grid", tag = "jobs",
    params(("study_id" = i64, Path)), request_body = NewGrid, responses((status = 201, body = Job), (status = 422)))]
async fn grid_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(new): Json<NewGrid>,
) -> HttpResult<Response> {
    let job = start_grid(&state, &access, new).await?;
    Ok((StatusCode::CREATED, Json(job)).into_response())
}

#[derive(Deserialize)]
struct GridForm {
    preset: String,
}

#[utoipa::path(post, path = "/studies/{study_id}/jobs/grid", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn grid_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<GridForm>,
) -> HttpResult<Response> {
    let new = NewGrid {
        preset: Some(form.preset),
        architectures: None,
        sets: None,
        config: None,
    };
    match start_grid(&state, &access, new).await {
        Ok(job) => Ok(redirect(
            &format!("/jobs/{}", job.id),
            Some("The paper's grid is queued."),
        )),
        Err(super::error::HttpError::Invalid(e)) => list(&state, access.study, ctx, Some(e)).await,
        Err(e) => Err(e),
    }
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/jobs", tag = "jobs",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Job])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Job>>> {
    Ok(Json(jobs::list(&state.store.db, access.study.id).await?))
}

/// Queues a training job: 6-fold cross-validation of a model on a dataset of the study.
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/jobs", tag = "jobs",
    params(("study_id" = i64, Path)), request_body = NewJob, responses((status = 201, body = Job), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(new): Json<NewJob>,
) -> HttpResult<Response> {
    let job = start(&state, &access, new).await?;
    Ok((StatusCode::CREATED, Json(job)).into_response())
}

#[utoipa::path(get, path = "/api/v1/jobs/{job_id}", tag = "jobs",
    params(("job_id" = i64, Path)), responses((status = 200, body = Job), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Job>> {
    Ok(Json(
        jobs::get(&state.store.db, JobId(access.target)).await?,
    ))
}

/// The job as it changes, as Server-Sent Events: `job` events with the whole job (status,
/// progress: fold, epoch, loss, accuracy, windows per second), the last one when it ends.
/// The stream also ends when the credential that opened it is revoked.
#[utoipa::path(get, path = "/api/v1/jobs/{job_id}/events", tag = "jobs",
    params(("job_id" = i64, Path)), responses((status = 200, content_type = "text/event-stream")))]
async fn events_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    credential: Credential,
) -> Sse<impl futures_core::Stream<Item = Result<Event, Infallible>>> {
    use futures_util::StreamExt as _;
    let id = JobId(access.target);
    let db = state.store.db.clone();
    let stream = job_changes(db, id).take_until(Box::pin(credential.revoked(state.clone())));
    Sse::new(stream).keep_alive(KeepAlive::default())
}

/// Polls the job's row and sends it whenever it changed, until it has ended.
fn job_changes(
    db: crate::store::Db,
    id: JobId,
) -> impl futures_core::Stream<Item = Result<Event, Infallible>> {
    futures_util::stream::unfold(
        (db, None::<String>, false),
        move |(db, last, ended)| async move {
            if ended {
                return None;
            }
            loop {
                let job = jobs::get(&db, id).await.ok()?;
                let (done, summary) = progress_of(&job);
                let event = JobEvent {
                    job: &job,
                    done,
                    summary,
                };
                let text = serde_json::to_string(&event).expect("a job serialises");
                let over = !job.status.is_live();
                if last.as_deref() != Some(text.as_str()) {
                    let event = Event::default().event("job").data(text.clone());
                    return Some((Ok(event), (db, Some(text), over)));
                }
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
        },
    )
}

/// A queued job is cancelled at once; a running one stops within a second or two.
#[utoipa::path(post, path = "/api/v1/jobs/{job_id}/cancel", tag = "jobs",
    params(("job_id" = i64, Path)), responses((status = 200, body = Job)))]
async fn cancel_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Job>> {
    Ok(Json(
        jobs::cancel(&state.store.db, JobId(access.target)).await?,
    ))
}

/// Queues a failed or cancelled job again.
#[utoipa::path(post, path = "/api/v1/jobs/{job_id}/retry", tag = "jobs",
    params(("job_id" = i64, Path)), responses((status = 200, body = Job)))]
async fn retry_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Job>> {
    Ok(Json(
        jobs::retry(&state.store.db, JobId(access.target)).await?,
    ))
}

/// A job's row on the page: what it trains and how far it is.
struct JobRow {
    job: Job,
    dataset: String,
    what: String,
    /// 0–1, from fold and epoch.
    done: f64,
    summary: String,
}

#[derive(Template)]
#[template(path = "jobs/list.html")]
struct ListPage {
    ctx: PageCtx,
    study: Study,
    rows: Vec<JobRow>,
    datasets: Vec<Dataset>,
    error: Option<Invalid>,
}

/// "40 s", "12 min", "3.5 h".
fn duration(seconds: f64) -> String {
    if seconds < 90.0 {
        format!("{seconds:.0} s")
    } else if seconds < 5400.0 {
        format!("{:.0} min", seconds / 60.0)
    } else {
        format!("{:.1} h", seconds / 3600.0)
    }
}

/// The estimate made when the job was queued, said as what it is: once the job runs, the
/// progress line's time left (measured) is the one to go by, and a finished job says how
/// long it took.
fn estimate(job: &Job, e: &crate::jobs::Estimate) -> String {
    let before = format!(
        "{} windows, at most about {} at {:.0} windows/s",
        e.windows,
        duration(e.seconds),
        e.windows_per_second
    );
    match (job.status, job.started_at, job.finished_at) {
        (jobs::JobStatus::Queued, ..) => format!("; {before}"),
        (_, Some(start), Some(end)) => format!(
            "; estimated when queued: {before}; took {}",
            duration((end - start) as f64)
        ),
        _ => format!("; estimated when queued: {before}"),
    }
}

fn row(job: Job, datasets: &[Dataset]) -> JobRow {
    let params: Option<TrainParams> = serde_json::from_value(job.params.0.clone()).ok();
    let runs = params.as_ref().map_or_else(Vec::new, TrainParams::all_runs);
    let dataset = match runs.as_slice() {
        [one] => datasets
            .iter()
            .find(|d| d.id == one.dataset_id)
            .map_or_else(|| "?".to_owned(), |d| d.name.clone()),
        many => format!("the paper's grid, {} runs", many.len()),
    };
    let what = match (runs.first(), &params) {
        (Some(first), Some(p)) => {
            let estimate = p.estimate.map_or_else(String::new, |e| estimate(&job, &e));
            let c = &first.config;
            let mut models: Vec<&str> = Vec::new();
            for r in &runs {
                if !models.contains(&r.config.architecture.title()) {
                    models.push(r.config.architecture.title());
                }
            }
            let every = match c.window_step {
                1 => "every window".to_owned(),
                n => format!("one window in {n}"),
            };
            format!(
                "{}, {} epochs at most, {every}{}{estimate}",
                models.join(" and "),
                c.max_epochs,
                if c.validation == crate::learn::train::Validation::Paper {
                    ", paper mode (monitors the test fold)"
                } else {
                    ""
                }
            )
        }
        _ => String::new(),
    };
    let (done, summary) = progress_of(&job);
    JobRow {
        job,
        dataset,
        what,
        done,
        summary,
    }
}

/// How far a job is (0–1) and a line saying where it is or what it found.
/// The time left if the rest goes as fast as what is done, every network running all its
/// epochs (early stopping ends most sooner, hence "at most").
fn remaining(elapsed_s: f64, done: f64) -> String {
    if done < 0.01 || elapsed_s < 1.0 {
        return String::new();
    }
    let left = elapsed_s * (1.0 - done) / done;
    format!(", at most about {} left", duration(left))
}

fn progress_of(job: &Job) -> (f64, String) {
    let progress = job.progress.as_ref().map(|p| &p.0);
    let num = |k: &str| progress.and_then(|p| p[k].as_f64()).unwrap_or(0.0);
    let runs = num("runs").max(1.0);
    // Each run trains its folds and then the network on everybody.
    let steps = (num("folds") + 1.0) * num("max_epochs");
    let done = if job.status == jobs::JobStatus::Succeeded {
        1.0
    } else if progress.is_some() {
        let run = ((num("fold") - 1.0) * num("max_epochs") + num("epoch")) / steps.max(1.0);
        ((num("run") - 1.0).max(0.0) + run) / runs
    } else {
        0.0
    };
    let pct = |v: &serde_json::Value| {
        v.as_f64()
            .map_or("?".into(), |v| format!("{:.1}\u{a0}%", v * 100.0))
    };
    let summary = match (&job.result, progress) {
        (Some(r), _) if r.0["cv"].is_object() => {
            let cv = &r.0["cv"];
            format!(
                "top-1 {} · top-2 {} · top-3 {} · ceiling {} · lookup baseline {}",
                pct(&cv["top_mean"][0]),
                pct(&cv["top_mean"][1]),
                pct(&cv["top_mean"][2]),
                pct(&cv["ceiling_mean"]),
                pct(&cv["baseline_mean"])
            )
        }
        (Some(r), _) => format!(
            "{} runs done: the results table is on the job's page",
            r.0["runs"].as_array().map_or(0, Vec::len)
        ),
        (None, Some(p)) => {
            let stage = if num("fold") > num("folds") {
                "the network on everybody".to_owned()
            } else {
                format!("fold {}/{}", num("fold"), num("folds"))
            };
            let run = if runs > 1.0 {
                format!(
                    "run {}/{} ({}), ",
                    num("run"),
                    runs,
                    p["name"].as_str().unwrap_or("?")
                )
            } else {
                String::new()
            };
            let elapsed = job
                .started_at
                .map_or(0.0, |t| (crate::store::now() - t) as f64);
            format!(
                "{run}{stage}, epoch {}/{}: loss {:.3}, accuracy {:.1}\u{a0}%, validation {:.1}\u{a0}% ({:.0} windows/s){}",
                num("epoch"),
                num("max_epochs"),
                num("loss"),
                num("accuracy") * 100.0,
                num("validation_accuracy") * 100.0,
                num("windows_per_second"),
                remaining(elapsed, done)
            )
        }
        (None, None) => job.error.clone().unwrap_or_default(),
    };
    (done, summary)
}

/// A job as the live pages hear it: the row, and how far it is in words.
#[derive(Serialize)]
struct JobEvent<'a> {
    #[serde(flatten)]
    job: &'a Job,
    done: f64,
    summary: String,
}

async fn list(
    state: &AppState,
    study: Study,
    ctx: PageCtx,
    error: Option<Invalid>,
) -> HttpResult<Response> {
    let datasets = datasets::list(&state.store.db, study.id).await?;
    let rows = jobs::list(&state.store.db, study.id)
        .await?
        .into_iter()
        .map(|j| row(j, &datasets))
        .collect();
    let page = ListPage {
        ctx: ctx.clone(),
        study,
        rows,
        datasets,
        error,
    };
    Ok(ctx.form(&page.error, &page))
}

#[utoipa::path(get, path = "/studies/{study_id}/jobs", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    list(&state, access.study, ctx, None).await
}

#[derive(Deserialize)]
struct JobForm {
    dataset_id: String,
    architecture: String,
    preset: String,
}

#[utoipa::path(post, path = "/studies/{study_id}/jobs", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<JobForm>,
) -> HttpResult<Response> {
    let parsed = form
        .dataset_id
        .parse()
        .map(DatasetId)
        .map_err(|_| Invalid::new("dataset_id", "choose a dataset"))
        .and_then(|d| {
            let a = Architecture::parse(&form.architecture)
                .map_err(|e| Invalid::new("architecture", e))?;
            Ok(NewJob {
                dataset_id: d,
                architecture: Some(a),
                preset: Some(form.preset.clone()),
                config: None,
            })
        });
    let started = match parsed {
        Ok(new) => start(&state, &access, new).await,
        Err(e) => Err(e.into()),
    };
    match started {
        Ok(_) => Ok(redirect(
            &format!("/studies/{}/jobs", access.study.id),
            Some("Job queued."),
        )),
        Err(super::error::HttpError::Invalid(e)) => list(&state, access.study, ctx, Some(e)).await,
        Err(e) => Err(e),
    }
}

#[utoipa::path(post, path = "/jobs/{job_id}/cancel", tag = "pages", params(("job_id" = i64, Path)), responses((status = 303)))]
async fn cancel_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    jobs::cancel(&state.store.db, JobId(access.target)).await?;
    Ok(redirect(
        &format!("/studies/{}/jobs", access.study.id),
        Some("Cancel requested."),
    ))
}

#[utoipa::path(post, path = "/jobs/{job_id}/retry", tag = "pages", params(("job_id" = i64, Path)), responses((status = 303)))]
async fn retry_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    jobs::retry(&state.store.db, JobId(access.target)).await?;
    Ok(redirect(
        &format!("/studies/{}/jobs", access.study.id),
        Some("Job queued again."),
    ))
}

/// One Figure 6 panel: accuracy against attempts, one line per model, with the top-1
/// ceiling and lookup baseline drawn across.
pub(super) struct Figure {
    pub(super) title: String,
    pub(super) lines: Vec<crate::plot::AttemptsLine>,
    /// (name, y, value in %) of the top-1 reference levels.
    pub(super) references: Vec<(&'static str, f32, f64)>,
}

pub(super) fn figure(title: String, runs: &[&RunResult]) -> Figure {
    let lines = crate::plot::attempts(
        &runs
            .iter()
            .map(|r| {
                (
                    r.cv.config.architecture.title().to_owned(),
                    r.cv.top_mean,
                    r.cv.top_sd,
                )
            })
            .collect::<Vec<_>>(),
    );
    // The same folds give every model of a dataset the same ceiling and baseline.
    let n = runs.len().max(1) as f64;
    let ceiling = runs.iter().map(|r| r.cv.ceiling_mean).sum::<f64>() / n;
    let baseline = runs.iter().map(|r| r.cv.baseline_mean).sum::<f64>() / n;
    let level = |v: f64| (200.0 * (1.0 - v.clamp(0.0, 1.0))) as f32;
    Figure {
        title,
        lines,
        references: vec![
            ("ceiling", level(ceiling), ceiling * 100.0),
            ("lookup baseline", level(baseline), baseline * 100.0),
        ],
    }
}

/// One Figure 6 panel per dataset, in the order the runs first name them, with a line for
/// every run on it.
pub(super) fn per_dataset(runs: &[&RunResult]) -> Vec<Figure> {
    let mut seen = Vec::new();
    let mut figures = Vec::new();
    for r in runs {
        if !seen.contains(&r.dataset_id) {
            seen.push(r.dataset_id);
            let same: Vec<&RunResult> = runs
                .iter()
                .copied()
                .filter(|o| o.dataset_id == r.dataset_id)
                .collect();
            figures.push(figure(r.dataset.clone(), &same));
        }
    }
    figures
}

#[derive(Template)]
#[template(path = "jobs/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    row: JobRow,
    /// Every finished run, in order (one for a `train` job).
    runs: Vec<RunResult>,
    /// A single run's folds.
    cv: Option<crate::learn::train::CvResult>,
    figures: Vec<Figure>,
}

fn runs_of(job: &Job) -> Vec<RunResult> {
    job.result
        .as_ref()
        .and_then(|r| serde_json::from_value(r.0["runs"].clone()).ok())
        .unwrap_or_default()
}

/// A job: what it runs, its progress, and once done its results: per fold with the ceiling
/// and the lookup baseline for one run, a results table for a grid, and accuracy against
/// the number of attempts (the paper's Figure 6), one line per model, per dataset.
#[utoipa::path(get, path = "/jobs/{job_id}", tag = "pages", params(("job_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let job = jobs::get(&state.store.db, JobId(access.target)).await?;
    let datasets = datasets::list(&state.store.db, access.study.id).await?;
    let runs = runs_of(&job);
    let figures = per_dataset(&runs.iter().collect::<Vec<_>>());
    let cv = match runs.as_slice() {
        [one] => Some(one.cv.clone()),
        _ => None,
    };
    Ok(ctx.ok(&ShowPage {
        ctx: ctx.clone(),
        study: access.study,
        row: row(job, &datasets),
        runs,
        cv,
        figures,
    }))
}

/// A grid's (or a run's) results table as CSV: one row per run.
#[utoipa::path(get, path = "/api/v1/jobs/{job_id}/results.csv", tag = "jobs",
    params(("job_id" = i64, Path)), responses((status = 200, content_type = "text/csv")))]
async fn results_csv(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    let job = jobs::get(&state.store.db, JobId(access.target)).await?;
    let body = crate::jobs::results_csv(&runs_of(&job));
    Ok(super::download::csv(
        body,
        &format!("job-{}-results.csv", job.id),
    ))
}

#[cfg(test)]
mod tests {
    use super::remaining;

    #[test]
    fn the_time_left_scales_what_is_done_and_says_nothing_before_it_can_know() {
        assert_eq!(remaining(60.0, 0.5), ", at most about 60 s left");
        assert_eq!(remaining(600.0, 0.125), ", at most about 70 min left");
        assert_eq!(remaining(3600.0, 0.25), ", at most about 3.0 h left");
        assert_eq!(remaining(30.0, 0.001), "");
    }
}

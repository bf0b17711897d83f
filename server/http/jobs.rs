//! Training jobs: start one (a dataset, a model, a preset), follow it live by Server-Sent
//! Events, cancel or retry it; the study's jobs page shows the queue with progress bars.

use std::convert::Infallible;
use std::time::Duration;

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Manage, StudyAccess};
use super::error::HttpResult;
use super::extract::{Form, Json};
use super::render::{PageCtx, redirect};
use crate::ids::{DatasetId, JobId};
use crate::jobs::TrainParams;
use crate::learn::model::Architecture;
use crate::learn::train::TrainConfig;
use crate::store::datasets::{self, Dataset};
use crate::store::jobs::{self, Job};
use crate::store::studies::Study;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(get_api))
        .routes(routes!(events_api))
        .routes(routes!(cancel_api))
        .routes(routes!(retry_api))
        .routes(routes!(list_page, create_page))
        .routes(routes!(cancel_page))
        .routes(routes!(retry_page))
        .routes(routes!(show_page))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
struct NewJob {
    dataset_id: DatasetId,
    /// `lstm` (default) or `transformer`.
    #[serde(default)]
    architecture: Option<Architecture>,
    /// `quick` (default: every 10th window, at most 10 epochs) or `paper`.
    #[serde(default)]
    preset: Option<String>,
    /// Replaces the preset's settings wholesale when given.
    #[serde(default)]
    config: Option<TrainConfig>,
}

async fn start(state: &AppState, access: &StudyAccess<Manage>, new: NewJob) -> HttpResult<Job> {
    let dataset = datasets::get(&state.store.db, access.study.id, new.dataset_id)
        .await
        .map_err(|_| Invalid::new("dataset_id", "is not a dataset of this study"))?;
    let architecture = new.architecture.unwrap_or(Architecture::Lstm);
    let config = match new.config {
        Some(c) => c,
        None => TrainConfig::preset(new.preset.as_deref().unwrap_or("quick"), architecture)
            .map_err(|e| Invalid::new("preset", e))?,
    };
    config.validate().map_err(|e| Invalid::new("config", e))?;
    let samples =
        crate::analysis::dataset_samples(&state.store, access.study.id, &dataset.spec).await?;
    let windows = samples
        .start
        .iter()
        .filter(|s| **s as usize % config.window_step == 0)
        .count();
    // The last finished run of this architecture measured the study's real throughput.
    let architecture = serde_json::to_value(config.architecture).expect("serialises");
    let measured = jobs::list(&state.store.db, access.study.id)
        .await?
        .into_iter()
        .filter(|j| j.status == "succeeded")
        .filter_map(|j| {
            let cv = &j.result.as_ref()?.0["cv"];
            (cv["config"]["architecture"] == architecture)
                .then(|| cv["windows_per_second"].as_f64())
                .flatten()
        })
        .next();
    let throughput =
        measured.unwrap_or_else(|| crate::jobs::default_throughput(config.architecture));
    let estimate = Some(crate::jobs::Estimate::of(windows, &config, throughput));
    let params = serde_json::to_value(TrainParams {
        dataset_id: new.dataset_id,
        config,
        estimate,
    })
    .expect("serialises");
    Ok(jobs::enqueue(
        &state.store.db,
        access.study.id,
        "train",
        &params,
        access.user.id,
    )
    .await?)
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
#[utoipa::path(get, path = "/api/v1/jobs/{job_id}/events", tag = "jobs",
    params(("job_id" = i64, Path)), responses((status = 200, content_type = "text/event-stream")))]
async fn events_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> Sse<impl futures_core::Stream<Item = Result<Event, Infallible>>> {
    let id = JobId(access.target);
    let db = state.store.db.clone();
    let stream = job_changes(db, id);
    Sse::new(stream).keep_alive(KeepAlive::default())
}

/// Polls the job's row and sends it whenever it changed, until it has ended.
fn job_changes(
    db: sqlx::SqlitePool,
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
                let text = serde_json::to_string(&job).expect("a job serialises");
                let over = !matches!(job.status.as_str(), "queued" | "running");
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

fn row(job: Job, datasets: &[Dataset]) -> JobRow {
    let params: Option<TrainParams> = serde_json::from_value(job.params.0.clone()).ok();
    let dataset = params
        .as_ref()
        .and_then(|p| datasets.iter().find(|d| d.id == p.dataset_id))
        .map_or_else(|| "?".to_owned(), |d| d.name.clone());
    let what = params.as_ref().map_or_else(String::new, |p| {
        let estimate = p.estimate.map_or_else(String::new, |e| {
            format!(
                "; {} windows, at most about {} at {:.0} windows/s",
                e.windows,
                duration(e.seconds),
                e.windows_per_second
            )
        });
        format!(
            "{:?}, {} epochs at most, every {} window(s){}{estimate}",
            p.config.architecture,
            p.config.max_epochs,
            p.config.window_step,
            if p.config.validation == crate::learn::train::Validation::Paper {
                ", paper mode (monitors the test fold)"
            } else {
                ""
            }
        )
    });
    let progress = job.progress.as_ref().map(|p| &p.0);
    let num = |k: &str| progress.and_then(|p| p[k].as_f64()).unwrap_or(0.0);
    let done = if job.status == "succeeded" {
        1.0
    } else if progress.is_some() {
        ((num("fold") - 1.0) * num("max_epochs") + num("epoch"))
            / (num("folds") * num("max_epochs")).max(1.0)
    } else {
        0.0
    };
    let summary = match (&job.result, progress) {
        (Some(r), _) => {
            let cv = &r.0["cv"];
            let pct = |v: &serde_json::Value| {
                v.as_f64()
                    .map_or("?".into(), |v| format!("{:.1} %", v * 100.0))
            };
            format!(
                "top-1 {} · top-2 {} · top-3 {} · ceiling {} · lookup baseline {}",
                pct(&cv["top_mean"][0]),
                pct(&cv["top_mean"][1]),
                pct(&cv["top_mean"][2]),
                pct(&cv["ceiling_mean"]),
                pct(&cv["baseline_mean"])
            )
        }
        (None, Some(_)) => format!(
            "fold {}/{}, epoch {}/{}: loss {:.3}, accuracy {:.1} %, validation {:.1} % ({:.0} windows/s)",
            num("fold"),
            num("folds"),
            num("epoch"),
            num("max_epochs"),
            num("loss"),
            num("accuracy") * 100.0,
            num("validation_accuracy") * 100.0,
            num("windows_per_second")
        ),
        (None, None) => job.error.clone().unwrap_or_default(),
    };
    JobRow {
        job,
        dataset,
        what,
        done,
        summary,
    }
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

#[derive(Template)]
#[template(path = "jobs/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    row: JobRow,
    cv: Option<crate::learn::train::CvResult>,
    lines: Vec<crate::plot::AttemptsLine>,
    /// (name, y, value in %) of the top-1 reference levels.
    references: Vec<(&'static str, f32, f64)>,
}

/// A job: what it runs, its progress, and once done its results per fold with the ceiling
/// and the lookup baseline, and accuracy against the number of attempts (the paper's Figure 6).
#[utoipa::path(get, path = "/jobs/{job_id}", tag = "pages", params(("job_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let job = jobs::get(&state.store.db, JobId(access.target)).await?;
    let datasets = datasets::list(&state.store.db, access.study.id).await?;
    let cv: Option<crate::learn::train::CvResult> = job
        .result
        .as_ref()
        .and_then(|r| serde_json::from_value(r.0["cv"].clone()).ok());
    let lines = cv.as_ref().map_or_else(Vec::new, |cv| {
        crate::plot::attempts(&[(
            format!("{:?}", cv.config.architecture),
            cv.top_mean,
            cv.top_sd,
        )])
    });
    // The ceiling and the lookup baseline are top-1 figures: drawn across the plot.
    let level = |v: f64| (200.0 * (1.0 - v.clamp(0.0, 1.0))) as f32;
    let references = cv.as_ref().map_or_else(Vec::new, |cv| {
        vec![
            ("ceiling", level(cv.ceiling_mean), cv.ceiling_mean * 100.0),
            (
                "lookup baseline",
                level(cv.baseline_mean),
                cv.baseline_mean * 100.0,
            ),
        ]
    });
    Ok(ctx.ok(&ShowPage {
        ctx: ctx.clone(),
        study: access.study,
        row: row(job, &datasets),
        cv,
        lines,
        references,
    }))
}

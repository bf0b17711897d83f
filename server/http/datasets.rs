//! Training sets: saved filters over a study's recordings, their sample counts per class and
//! per participant, the paper's eight configurations in one click, and exports (`.npy`, CSV)
//! for training elsewhere on exactly the same data.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Manage, StudyAccess};
use super::download::Format;
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json, Path, Query};
use super::render::{PageCtx, redirect};
use super::{AppState, download};
use crate::app;
use crate::gaze::labels::LabelSet;
use crate::ids::{DatasetId, VideoId};
use crate::learn::{DatasetSpec, Samples, export};
use crate::store::datasets::{self, Dataset};
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::study::{Group, Invalid, VideoKind};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(paper_api))
        .routes(routes!(get_api, delete_api))
        .routes(routes!(export_api))
        .routes(routes!(list_page, create_page))
        .routes(routes!(paper_page))
        .routes(routes!(show_page))
}

#[derive(Deserialize, utoipa::ToSchema)]
struct NewDataset {
    name: String,
    #[serde(default)]
    spec: DatasetSpec,
}

/// A dataset with what it holds now.
#[derive(Serialize, utoipa::ToSchema)]
struct Summary {
    #[serde(flatten)]
    dataset: Dataset,
    samples: usize,
    /// (label, windows) in the label set's order.
    per_class: Vec<(String, usize)>,
    /// (participant code, windows).
    per_participant: Vec<(String, usize)>,
    /// The annotation (each video's reference) and version whose scenes made the windows.
    scenes: Vec<crate::store::annotations::SceneUsed>,
}

async fn materialise(state: &AppState, d: &Dataset) -> HttpResult<Samples> {
    Ok(crate::app::datasets::dataset_samples(&state.store, d.study_id, &d.spec).await?)
}

async fn summary(state: &AppState, dataset: Dataset, s: &Samples) -> HttpResult<Summary> {
    let names = dataset.spec.set.names();
    let scenes = crate::store::annotations::references(&state.store.db, dataset.study_id)
        .await?
        .into_iter()
        .filter(|u| s.video.contains(&u.video_id))
        .collect();
    Ok(Summary {
        samples: s.len(),
        per_class: names
            .into_iter()
            .zip(s.per_class(dataset.spec.set.count()))
            .collect(),
        per_participant: s.per_participant(),
        scenes,
        dataset,
    })
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/datasets", tag = "datasets",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Dataset])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Dataset>>> {
    Ok(Json(
        datasets::list(&state.store.db, access.study.id).await?,
    ))
}

/// Saves a filter (groups, videos or video kinds, participants, label set, step).
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/datasets", tag = "datasets",
    params(("study_id" = i64, Path)), request_body = NewDataset,
    responses((status = 201, body = Summary), (status = 409), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(new): Json<NewDataset>,
) -> HttpResult<Response> {
    let d = app::datasets::create(&state.store, access.study.id, &new.name, new.spec).await?;
    let s = materialise(&state, &d).await?;
    Ok((StatusCode::CREATED, Json(summary(&state, d, &s).await?)).into_response())
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct SetQuery {
    /// `L5` (default) or `L13`.
    set: Option<String>,
}

/// `L5` unless another set is named.
fn set_of(name: Option<&str>) -> Result<LabelSet, Invalid> {
    name.map_or(Ok(LabelSet::L5), LabelSet::parse)
}

/// The paper's eight configurations for a label set ({children, adults} × {animation, live
/// action}, both groups per video kind, both kinds per group); existing ones are kept.
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/datasets/paper", tag = "datasets",
    params(("study_id" = i64, Path), SetQuery), responses((status = 200, body = [Dataset])))]
async fn paper_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<SetQuery>,
) -> HttpResult<Json<Vec<Dataset>>> {
    Ok(Json(
        app::datasets::create_paper(&state.store, access.study.id, set_of(q.set.as_deref())?)
            .await?,
    ))
}

async fn find(state: &AppState, access: &StudyAccess<Manage>, id: i64) -> HttpResult<Dataset> {
    Ok(app::datasets::in_study(&state.store, access.study.id, DatasetId(id)).await?)
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/datasets/{dataset_id}", tag = "datasets",
    params(("study_id" = i64, Path), ("dataset_id" = i64, Path)), responses((status = 200, body = Summary), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, id)): Path<(i64, i64)>,
) -> HttpResult<Json<Summary>> {
    let d = find(&state, &access, id).await?;
    let s = materialise(&state, &d).await?;
    Ok(Json(summary(&state, d, &s).await?))
}

#[utoipa::path(delete, path = "/api/v1/studies/{study_id}/datasets/{dataset_id}", tag = "datasets",
    params(("study_id" = i64, Path), ("dataset_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, id)): Path<(i64, i64)>,
) -> HttpResult<StatusCode> {
    let d = find(&state, &access, id).await?;
    datasets::delete(&state.store.db, access.study.id, d.id).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct ExportQuery {
    /// `x` (X.npy, float32 n×30×28), `y` (y.npy, int64 n), `groups` (groups.npy, participant
    /// codes), `start` (start.npy, each window's first frame, int64 n) or `csv` (one row per
    /// window and step).
    file: String,
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/datasets/{dataset_id}/export", tag = "datasets",
    params(("study_id" = i64, Path), ("dataset_id" = i64, Path), ExportQuery),
    responses((status = 200, description = ".npy or CSV"), (status = 400)))]
async fn export_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, id)): Path<(i64, i64)>,
    Query(q): Query<ExportQuery>,
) -> HttpResult<Response> {
    let d = find(&state, &access, id).await?;
    let s = materialise(&state, &d).await?;
    let npy = Format::Npy;
    Ok(match q.file.as_str() {
        "x" => npy.file(export::x_npy(&s), &format!("dataset-{id}-X.npy")),
        "y" => npy.file(export::y_npy(&s), &format!("dataset-{id}-y.npy")),
        "groups" => npy.file(export::groups_npy(&s), &format!("dataset-{id}-groups.npy")),
        "start" => npy.file(export::start_npy(&s), &format!("dataset-{id}-start.npy")),
        "csv" => download::csv(export::csv(&s), &format!("dataset-{id}.csv")),
        other => {
            return Err(HttpError::BadRequest(format!(
                "file must be x, y, groups, start or csv, not '{other}'"
            )));
        }
    })
}

#[derive(Template)]
#[template(path = "datasets/list.html")]
struct ListPage {
    ctx: PageCtx,
    study: Study,
    datasets: Vec<Dataset>,
    videos: Vec<Video>,
    error: Option<Invalid>,
}

#[utoipa::path(get, path = "/studies/{study_id}/datasets", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    list(&state, access.study, ctx, None).await
}

async fn list(
    state: &AppState,
    study: Study,
    ctx: PageCtx,
    error: Option<Invalid>,
) -> HttpResult<Response> {
    let page = ListPage {
        ctx: ctx.clone(),
        datasets: datasets::list(&state.store.db, study.id).await?,
        videos: videos::list(&state.store.db, study.id).await?,
        study,
        error,
    };
    Ok(ctx.form(&page.error, &page))
}

/// The custom dataset form: checkboxes arrive as repeated fields.
#[derive(Deserialize, Default)]
#[serde(default)]
struct DatasetForm {
    name: String,
    group: Vec<String>,
    video: Vec<String>,
    set: String,
    step: String,
}

impl DatasetForm {
    fn spec(&self) -> Result<DatasetSpec, Invalid> {
        let groups = self
            .group
            .iter()
            .map(|g| Group::parse(g))
            .collect::<Result<_, _>>()?;
        let video_ids = self
            .video
            .iter()
            .map(|v| {
                v.parse()
                    .map(VideoId)
                    .map_err(|_| Invalid::new("video", "must be video ids"))
            })
            .collect::<Result<_, _>>()?;
        let step = self
            .step
            .trim()
            .parse()
            .map_err(|_| Invalid::new("step", "must be a whole number of frames"))?;
        Ok(DatasetSpec {
            groups,
            video_ids,
            video_kinds: Vec::<VideoKind>::new(),
            participants: Vec::new(),
            set: LabelSet::parse(&self.set)?,
            step,
        })
    }
}

#[utoipa::path(post, path = "/studies/{study_id}/datasets", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    axum_extra::extract::Form(form): axum_extra::extract::Form<DatasetForm>,
) -> HttpResult<Response> {
    let made = match form.spec() {
        Ok(spec) => app::datasets::create(&state.store, access.study.id, &form.name, spec)
            .await
            .map_err(HttpError::from),
        Err(e) => Err(e.into()),
    };
    match made {
        Ok(d) => Ok(redirect(
            &format!("/studies/{}/datasets/{}", access.study.id, d.id),
            Some("Dataset saved."),
        )),
        Err(HttpError::Invalid(e)) => list(&state, access.study, ctx, Some(e)).await,
        Err(HttpError::Conflict(message)) => {
            list(
                &state,
                access.study,
                ctx,
                Some(Invalid::new("name", message)),
            )
            .await
        }
        Err(e) => Err(e),
    }
}

#[derive(Deserialize)]
struct PaperForm {
    set: String,
}

#[utoipa::path(post, path = "/studies/{study_id}/datasets/paper", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303)))]
async fn paper_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Form(form): Form<PaperForm>,
) -> HttpResult<Response> {
    let made = app::datasets::create_paper(&state.store, access.study.id, set_of(Some(&form.set))?)
        .await?;
    Ok(redirect(
        &format!("/studies/{}/datasets", access.study.id),
        Some(&format!(
            "The paper's {} configurations are ready.",
            made.len()
        )),
    ))
}

#[derive(Template)]
#[template(path = "datasets/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    summary: Summary,
    videos: Vec<Video>,
}

impl ShowPage {
    fn describe(&self) -> String {
        let s = &self.summary.dataset.spec;
        let list = |v: Vec<String>, all: &str| {
            if v.is_empty() {
                all.to_owned()
            } else {
                v.join(", ")
            }
        };
        let videos = if s.video_ids.is_empty() {
            list(
                s.video_kinds
                    .iter()
                    .map(|k| k.as_str().replace('_', " "))
                    .collect(),
                "all videos",
            )
        } else {
            list(
                s.video_ids
                    .iter()
                    .map(|v| {
                        self.videos
                            .iter()
                            .find(|x| x.id == *v)
                            .map_or_else(|| v.to_string(), |x| x.title.clone())
                    })
                    .collect(),
                "all videos",
            )
        };
        format!(
            "{}; {}; {}; {:?} labels; a window every {} frame(s)",
            list(
                s.groups.iter().map(|g| g.as_str().to_owned()).collect(),
                "both groups"
            ),
            videos,
            list(s.participants.clone(), "every participant"),
            s.set,
            s.step
        )
    }
}

#[utoipa::path(get, path = "/studies/{study_id}/datasets/{dataset_id}", tag = "pages",
    params(("study_id" = i64, Path), ("dataset_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, id)): Path<(i64, i64)>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let d = find(&state, &access, id).await?;
    let s = materialise(&state, &d).await?;
    Ok(ctx.ok(&ShowPage {
        ctx: ctx.clone(),
        videos: videos::list(&state.store.db, access.study.id).await?,
        study: access.study,
        summary: summary(&state, d, &s).await?,
    }))
}

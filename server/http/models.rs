//! The model registry of a study: every trained run's networks with their configuration and
//! cross-validation results, their weights for download, and the comparison of two models'
//! decisions (the paper's similarity of top-1 predictions over all fold pairs).

use askama::Template;
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::auth::{Manage, Staff, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::{Json, Query};
use super::jobs::{Figure, figure, per_dataset};
use super::render::{PageCtx, redirect};
use super::{AppState, download, upload};
use crate::app::datasets::SimilarityInputs;
use crate::app::inference::External;
use crate::app::models::{Comparison, Pair, compare, run_of};
use crate::gaze::labels::LabelSet;
use crate::ids::{ModelId, StudyId};
use crate::jobs::RunResult;
use crate::learn::similarity::Similarity;
use crate::store::models::{self, Model};
use crate::store::studies::Study;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api))
        // The upload streams under the model file's own limit.
        .routes(routes!(register_api).layer(axum::extract::DefaultBodyLimit::disable()))
        .routes(routes!(get_api, delete_api))
        .routes(routes!(weights_api))
        .routes(routes!(similarity_api))
        .routes(routes!(list_page))
        .routes(routes!(show_page))
        .routes(routes!(compare_page))
        .routes(routes!(delete_page))
        // The upload streams under the model file's own limit.
        .routes(routes!(external_page).layer(axum::extract::DefaultBodyLimit::disable()))
}

/// A registry entry with what its row alone does not say.
#[derive(Serialize, utoipa::ToSchema)]
pub(super) struct ModelView {
    #[serde(flatten)]
    model: Model,
    /// Label names, in the order of the network's outputs.
    labels: Vec<String>,
    /// Trainable parameters (57,157 / 57,677 for the LSTM on L5 / L13; 65,961 / 66,193 for
    /// the Transformer, as in the paper).
    parameters: Option<usize>,
}

pub(super) fn view(model: Model) -> ModelView {
    let set = model.label_set;
    ModelView {
        labels: set.names(),
        parameters: model.architecture.map(|a| a.parameters(set.count())),
        model,
    }
}

/// An ONNX gaze model is a few hundred kilobytes; anything this big is not one.
const MAX_MODEL_BYTES: u64 = 256 << 20;

/// The upload limit of an ONNX model file.
pub(super) fn model_limit(state: &AppState) -> upload::Limit {
    upload::Limit::at_most(
        state,
        MAX_MODEL_BYTES,
        "a gaze model is a few hundred kilobytes, and no model file may be larger",
    )
}

/// The multipart form of an external model, for the OpenAPI document.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
struct ModelForm {
    study_id: i64,
    /// `L5` or `L13`.
    label_set: String,
    name: String,
    /// The ONNX file (at most 256 MiB).
    #[schema(format = Binary, content_media_type = "application/octet-stream")]
    file: String,
}

/// Registers an external ONNX model (a Keras model converted with tf2onnx, say) in a study:
/// a form with `study_id`, `label_set` (L5 or L13), `name` and the `file`. The model must
/// take raw windows [batch, 30, 28] and give one probability per label of the set; it is
/// checked by running it on one window before anything is stored.
#[utoipa::path(post, path = "/api/v1/models", tag = "inference",
    request_body(content = ModelForm, content_type = "multipart/form-data"),
    responses((status = 201, body = ModelView), (status = 413), (status = 422), (status = 503)))]
async fn register_api(
    State(state): State<AppState>,
    Staff(user): Staff,
    request: Request,
) -> HttpResult<(StatusCode, Json<ModelView>)> {
    state.runtime.environment()?;
    let upload =
        upload::receive_within(&state, request, "an ONNX model file", model_limit(&state)).await?;
    let study: i64 = upload
        .field("study_id")
        .parse()
        .map_err(|_| Invalid::new("study_id", "must be the id of a study"))?;
    let access = StudyAccess::<Manage>::check(&state, user, StudyId(study), study, "study").await?;
    let model = register(&state, &access, &upload).await?;
    Ok((StatusCode::CREATED, Json(view(model))))
}

/// Reads the uploaded file and registers it (checked by running it) in the study.
async fn register(
    state: &AppState,
    access: &StudyAccess<Manage>,
    upload: &upload::Upload,
) -> HttpResult<Model> {
    let set = LabelSet::parse(upload.field("label_set"))?;
    let bytes = tokio::fs::read(upload.file.path())
        .await
        .map_err(HttpError::internal)?;
    let external = External {
        study: access.study.id,
        by: access.user.id,
        set,
        name: upload.field("name"),
        file_name: &upload.file_name,
        bytes,
    };
    Ok(state.inference().register(external).await?)
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/models", tag = "models",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Model])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Model>>> {
    Ok(Json(models::list(&state.store.db, access.study.id).await?))
}

#[utoipa::path(get, path = "/api/v1/models/{model_id}", tag = "models",
    params(("model_id" = i64, Path)), responses((status = 200, body = ModelView), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<ModelView>> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    Ok(Json(view(model)))
}

#[utoipa::path(delete, path = "/api/v1/models/{model_id}", tag = "models",
    params(("model_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<StatusCode> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    state.inference().remove(&model).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The networks as safetensors: `fold1` … `foldN` and `all`, each with its
/// `normalisation.mean` and `normalisation.sd` over the 28 features.
#[utoipa::path(get, path = "/api/v1/models/{model_id}/weights", tag = "models",
    params(("model_id" = i64, Path)), responses((status = 200, content_type = "application/octet-stream")))]
async fn weights_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    let bytes = models::weights(&state.store, &model).await?;
    Ok(download::file(
        bytes,
        "application/octet-stream",
        &format!("model-{}.safetensors", model.id),
    ))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct CompareQuery {
    /// The model to compare with, of the same study and label set.
    other: i64,
    /// Compare on every n-th window (default 5; 1 = every window).
    step: Option<usize>,
    /// `test` (default, the paper's: the datasets' windows with a valid target, once per
    /// participant who watched) or `video` (every window of the videos, once).
    inputs: Option<String>,
}

impl CompareQuery {
    fn pair(self, model: ModelId) -> HttpResult<Pair> {
        Ok(Pair {
            model,
            other: ModelId(self.other),
            step: self.step,
            inputs: self
                .inputs
                .as_deref()
                .map(SimilarityInputs::parse)
                .transpose()?,
        })
    }
}

/// How often two models make the same top-1 decision on the same scene: every fold network
/// of one against every fold network of the other (6 × 6 pairs), on the test windows of
/// their datasets (the paper's) or every window of their videos, and the pairs' mean ± SD.
#[utoipa::path(get, path = "/api/v1/models/{model_id}/similarity", tag = "models",
    params(("model_id" = i64, Path), CompareQuery),
    responses((status = 200, body = Comparison), (status = 422)))]
async fn similarity_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<CompareQuery>,
) -> HttpResult<Json<Comparison>> {
    let pair = q.pair(ModelId(access.target))?;
    Ok(Json(compare(&state.store, access.study.id, pair).await?))
}

/// A table of shaded cells: a confusion matrix or the fold pairs' agreement.
struct Matrix {
    columns: Vec<String>,
    /// (row name, cells of (text, shade in tenths, 0–10)).
    rows: Vec<(String, Vec<(String, u8)>)>,
}

/// A share (0–1) as one of the stylesheet's eleven shades.
fn shade(share: f64) -> u8 {
    (share.clamp(0.0, 1.0) * 10.0).round() as u8
}

fn confusion(run: &RunResult) -> Matrix {
    let names = run.label_set.names();
    let n = names.len();
    let mut sum = vec![vec![0usize; n]; n];
    for f in &run.cv.folds {
        for (i, row) in f.confusion.iter().enumerate().take(n) {
            for (j, v) in row.iter().enumerate().take(n) {
                sum[i][j] += v;
            }
        }
    }
    Matrix {
        columns: names.clone(),
        rows: names
            .into_iter()
            .zip(&sum)
            .map(|(name, row)| {
                let total = row.iter().sum::<usize>().max(1) as f64;
                let cells = row
                    .iter()
                    .map(|&v| (v.to_string(), shade(v as f64 / total)));
                (name, cells.collect())
            })
            .collect(),
    }
}

fn agreement(s: &Similarity) -> Matrix {
    let fold = |k: usize| format!("fold {}", k + 1);
    Matrix {
        columns: (0..s.pairs.first().map_or(0, Vec::len)).map(fold).collect(),
        rows: s
            .pairs
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let cells = row
                    .iter()
                    .map(|&v| (format!("{:.1}\u{a0}%", v * 100.0), shade(v)));
                (fold(i), cells.collect())
            })
            .collect(),
    }
}

#[derive(Template)]
#[template(path = "models/list.html")]
struct ListPage {
    ctx: PageCtx,
    study: Study,
    models: Vec<(Model, Option<RunResult>)>,
    /// Figure 6 per dataset, one line per model trained on it.
    figures: Vec<Figure>,
    /// Why ONNX Runtime is missing, when it is.
    runtime: Option<String>,
    /// Why an external model was refused.
    error: Option<String>,
}

/// The registry: every model with its headline accuracy, a form comparing two, and one
/// registering an external ONNX model.
#[utoipa::path(get, path = "/studies/{study_id}/models", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let page = list(&state, ctx.clone(), access.study, None).await?;
    Ok(ctx.ok(&page))
}

async fn list(
    state: &AppState,
    ctx: PageCtx,
    study: Study,
    error: Option<String>,
) -> HttpResult<ListPage> {
    let models: Vec<(Model, Option<RunResult>)> = models::list(&state.store.db, study.id)
        .await?
        .into_iter()
        .map(|m| {
            let run = run_of(&m);
            (m, run)
        })
        .collect();
    let runs: Vec<&RunResult> = models.iter().filter_map(|(_, r)| r.as_ref()).collect();
    let figures = per_dataset(&runs);
    Ok(ListPage {
        ctx,
        study,
        models,
        figures,
        runtime: state.runtime.environment().err().map(|e| e.to_string()),
        error,
    })
}

/// The page form of `POST /api/v1/models`: registers an external ONNX model in the study.
#[utoipa::path(post, path = "/studies/{study_id}/models/external", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn external_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    request: axum::extract::Request,
) -> HttpResult<Response> {
    let limit = model_limit(&state);
    let registered =
        match upload::receive_within(&state, request, "an ONNX model file", limit).await {
            Ok(upload) => register(&state, &access, &upload).await,
            Err(e) => Err(e),
        };
    match registered {
        Ok(model) => Ok(redirect(
            &format!("/models/{}", model.id),
            Some("Model registered: it ran on a window of the declared shape."),
        )),
        Err(err) => {
            let status = err.status();
            let page = list(&state, ctx.clone(), access.study, Some(err.to_string())).await?;
            Ok(ctx.render(status, &page))
        }
    }
}

#[derive(Template)]
#[template(path = "models/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    view: ModelView,
    run: Option<RunResult>,
    figures: Vec<Figure>,
    confusion: Option<Matrix>,
    others: Vec<Model>,
}

/// A model: what it is (architecture, label set, parameter count, configuration), how it
/// did (folds, Figure 6, confusion matrix) and its downloads.
#[utoipa::path(get, path = "/models/{model_id}", tag = "pages", params(("model_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    let run = run_of(&model);
    let others = models::list(&state.store.db, access.study.id)
        .await?
        .into_iter()
        .filter(|m| m.id != model.id && m.label_set == model.label_set && !m.source.is_external())
        .collect();
    Ok(ctx.ok(&ShowPage {
        ctx: ctx.clone(),
        study: access.study,
        figures: run
            .iter()
            .map(|r| figure(model.name.clone(), &[r]))
            .collect(),
        confusion: run.as_ref().map(confusion),
        run,
        others,
        view: view(model),
    }))
}

#[derive(Template)]
#[template(path = "models/compare.html")]
struct ComparePage {
    ctx: PageCtx,
    study: Study,
    comparison: Comparison,
    matrix: Matrix,
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct PairQuery {
    /// The first model.
    model: i64,
    /// The model to compare with, of the same study and label set.
    other: i64,
    /// Compare on every n-th window (default 5; 1 = every window).
    step: Option<usize>,
    /// `test` (default) or `video`, as the similarity API.
    inputs: Option<String>,
}

#[utoipa::path(get, path = "/studies/{study_id}/models/compare", tag = "pages",
    params(("study_id" = i64, Path), PairQuery), responses((status = 200), (status = 422)))]
async fn compare_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<PairQuery>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let pair = CompareQuery {
        other: q.other,
        step: q.step,
        inputs: q.inputs,
    }
    .pair(ModelId(q.model))?;
    let comparison = compare(&state.store, access.study.id, pair).await?;
    Ok(ctx.ok(&ComparePage {
        ctx: ctx.clone(),
        study: access.study,
        matrix: agreement(&comparison.similarity),
        comparison,
    }))
}

#[utoipa::path(post, path = "/models/{model_id}/delete", tag = "pages", params(("model_id" = i64, Path)), responses((status = 303)))]
async fn delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    let model = models::get(&state.store.db, ModelId(access.target)).await?;
    state.inference().remove(&model).await?;
    Ok(redirect(
        &format!("/studies/{}/models", access.study.id),
        Some("Model deleted."),
    ))
}

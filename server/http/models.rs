//! The model registry of a study: every trained run's networks with their configuration and
//! cross-validation results, their weights for download, and the comparison of two models'
//! decisions (the paper's similarity of top-1 predictions over all fold pairs).

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::auth::{Manage, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::{Json, Query};
use super::jobs::{Figure, figure, per_dataset};
use super::render::{PageCtx, redirect};
use super::{AppState, download};
use crate::app::datasets::SimilarityInputs;
use crate::gaze::labels::LabelSet;
use crate::ids::ModelId;
use crate::jobs::RunResult;
use crate::learn::DatasetSpec;
use crate::learn::model::Architecture;
use crate::learn::network::{self, Network};
use crate::learn::similarity::{Similarity, similarity};
use crate::store::models::{self, Model};
use crate::store::studies::Study;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api))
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

fn architecture_of(model: &Model) -> Option<Architecture> {
    model
        .architecture
        .as_deref()
        .and_then(|a| Architecture::parse(a).ok())
}

pub(super) fn set_of(model: &Model) -> HttpResult<LabelSet> {
    LabelSet::parse(&model.label_set).map_err(HttpError::internal)
}

pub(super) fn view(model: Model) -> HttpResult<ModelView> {
    let set = set_of(&model)?;
    let parameters = architecture_of(&model).map(|a| a.parameters(set.count()));
    Ok(ModelView {
        labels: set.names(),
        parameters,
        model,
    })
}

/// The run that trained the model, with the model's own id.
fn run_of(model: &Model) -> Option<RunResult> {
    let mut run: RunResult = serde_json::from_value(model.result.as_ref()?.0.clone()).ok()?;
    run.model_id = model.id;
    Some(run)
}

/// Which of a model's networks to load.
pub(super) enum Networks {
    /// The cross-validation's, one per fold (comparisons).
    Folds,
    /// The one trained on everybody (ONNX export, robots).
    Everybody,
}

/// The model's networks of one kind, read from its weights file.
pub(super) async fn networks(
    state: &AppState,
    model: &Model,
    which: Networks,
) -> HttpResult<Vec<Network>> {
    let architecture = architecture_of(model).ok_or_else(|| {
        Invalid::new(
            "model",
            format!(
                "model {} was not trained here; it has no training-engine weights",
                model.id
            ),
        )
    })?;
    let bytes = models::weights(&state.store, model).await?;
    let mut names = network::names(model.folds as usize);
    // The names are the folds', then the one trained on everybody.
    let everybody = names.split_off(model.folds as usize);
    let names = match which {
        Networks::Folds => names,
        Networks::Everybody => everybody,
    };
    let labels = set_of(model)?.count();
    tokio::task::spawn_blocking(move || network::load(&bytes, architecture, labels, &names))
        .await
        .map_err(HttpError::internal)?
        .map_err(HttpError::internal)
}

async fn model_in(state: &AppState, study: &Study, id: ModelId) -> HttpResult<Model> {
    match models::get(&state.store.db, id).await {
        Ok(m) if m.study_id == study.id => Ok(m),
        Ok(_) | Err(crate::store::StoreError::NotFound) => Err(HttpError::NotFound("model")),
        Err(e) => Err(e.into()),
    }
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
    Ok(Json(view(model)?))
}

#[utoipa::path(delete, path = "/api/v1/models/{model_id}", tag = "models",
    params(("model_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<StatusCode> {
    remove(&state, ModelId(access.target)).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Deletes the model and drops its ONNX Runtime sessions.
async fn remove(state: &AppState, id: ModelId) -> HttpResult<()> {
    let model = models::get(&state.store.db, id).await?;
    models::delete(&state.store, model.id).await?;
    state.pools.remove(&model.blob_sha256);
    Ok(())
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

/// Both models' results and their agreement.
#[derive(Serialize, utoipa::ToSchema)]
struct Comparison {
    model: Model,
    other: Model,
    /// Which windows the agreement is over.
    inputs: SimilarityInputs,
    step: usize,
    similarity: Similarity,
}

async fn compare(
    state: &AppState,
    study: &Study,
    model: ModelId,
    q: &CompareQuery,
) -> HttpResult<Comparison> {
    let model = model_in(state, study, model).await?;
    let other = model_in(state, study, ModelId(q.other)).await?;
    if model.label_set != other.label_set {
        return Err(Invalid::new(
            "other",
            format!(
                "models of different label sets ({} and {}) do not decide between the same labels",
                model.label_set, other.label_set
            ),
        )
        .into());
    }
    let step = q.step.unwrap_or(5);
    if !(1..=1000).contains(&step) {
        return Err(Invalid::new("step", "must be 1 to 1000").into());
    }
    let specs: Vec<DatasetSpec> = [&model, &other]
        .iter()
        .filter_map(|m| serde_json::from_value(m.spec.as_ref()?.0.clone()).ok())
        .collect();
    let inputs = q
        .inputs
        .as_deref()
        .map_or(Ok(SimilarityInputs::Test), SimilarityInputs::parse)?;
    let x = crate::app::datasets::similarity_windows(
        &state.store,
        study.id,
        &specs.iter().collect::<Vec<_>>(),
        step,
        inputs,
    )
    .await?;
    let (a, b) = (
        networks(state, &model, Networks::Folds).await?,
        networks(state, &other, Networks::Folds).await?,
    );
    let similarity = tokio::task::spawn_blocking(move || similarity(&a, &b, &x))
        .await
        .map_err(HttpError::internal)?
        .map_err(HttpError::internal)?;
    Ok(Comparison {
        model,
        other,
        inputs,
        step,
        similarity,
    })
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
    let model = ModelId(access.target);
    Ok(Json(compare(&state, &access.study, model, &q).await?))
}

/// A table of shaded cells: a confusion matrix or the fold pairs' agreement.
struct Matrix {
    columns: Vec<String>,
    /// (row name, cells of (text, shade 0–1)).
    rows: Vec<(String, Vec<(String, f64)>)>,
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
                let cells = row.iter().map(|&v| (v.to_string(), v as f64 / total));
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
                let cells = row.iter().map(|&v| (format!("{:.1} %", v * 100.0), v));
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
    let limit = super::inference::model_limit(&state);
    let registered =
        match super::upload::receive_within(&state, request, "an ONNX model file", limit).await {
            Ok(upload) => super::inference::register(&state, &access, &upload).await,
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
        view: view(model)?,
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
    };
    let comparison = compare(&state, &access.study, ModelId(q.model), &pair).await?;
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
    remove(&state, ModelId(access.target)).await?;
    Ok(redirect(
        &format!("/studies/{}/models", access.study.id),
        Some("Model deleted."),
    ))
}

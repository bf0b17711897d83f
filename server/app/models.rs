//! The model registry's use cases that need more than a row: a model's networks read from
//! its weights, and how often two models decide alike.
//!
//! Names: a *model* is a registry entry (`store::models::Model`); a *network* is the
//! trained candle network inside it (`learn::network::Network`), one per fold and one
//! trained on everybody.

use serde::Serialize;

use super::datasets::{SimilarityInputs, similarity_windows};
use super::{AppError, AppResult};
use crate::ids::{ModelId, StudyId};
use crate::jobs::RunResult;
use crate::learn::DatasetSpec;
use crate::learn::network::{self, Network};
use crate::learn::similarity::{Similarity, similarity};
use crate::store::Store;
use crate::store::models::{self, Model};
use crate::study::Invalid;

/// Which of a model's networks to load.
pub enum Networks {
    /// The cross-validation's, one per fold (comparisons).
    Folds,
    /// The one trained on everybody (ONNX export, robots).
    Everybody,
}

/// The model's networks of one kind, read from its weights file.
pub async fn networks(store: &Store, model: &Model, which: Networks) -> AppResult<Vec<Network>> {
    let architecture = model.architecture.ok_or_else(|| {
        Invalid::new(
            "model",
            format!(
                "model {} was not trained here; it has no training-engine weights",
                model.id
            ),
        )
    })?;
    let bytes = models::weights(store, model).await?;
    let mut names = network::names(model.folds as usize);
    // The names are the folds', then the one trained on everybody.
    let everybody = names.split_off(model.folds as usize);
    let names = match which {
        Networks::Folds => names,
        Networks::Everybody => everybody,
    };
    let labels = model.label_set.count();
    tokio::task::spawn_blocking(move || network::load(&bytes, architecture, labels, &names))
        .await
        .map_err(AppError::internal)?
        .map_err(AppError::internal)
}

/// A model of the study: another study's model is, for this study, no model at all.
pub async fn in_study(store: &Store, study: StudyId, id: ModelId) -> AppResult<Model> {
    match models::get(&store.db, id).await {
        Ok(m) if m.study_id == study => Ok(m),
        Ok(_) => Err(AppError::NotFound("model")),
        Err(e) => Err(AppError::not_found("model")(e)),
    }
}

/// The run that trained the model, with the model's own id.
pub fn run_of(model: &Model) -> Option<RunResult> {
    let mut run: RunResult = serde_json::from_value(model.result.as_ref()?.0.clone()).ok()?;
    run.model_id = model.id;
    Some(run)
}

/// Two models, and how often their networks decide alike.
#[derive(Serialize, utoipa::ToSchema)]
pub struct Comparison {
    pub model: Model,
    pub other: Model,
    /// Which windows the agreement is over.
    pub inputs: SimilarityInputs,
    pub step: usize,
    pub similarity: Similarity,
}

/// What to compare: two models of a study, on every `step`-th window of `inputs`.
pub struct Pair {
    pub model: ModelId,
    pub other: ModelId,
    /// Default 5.
    pub step: Option<usize>,
    /// Default: the datasets' test windows.
    pub inputs: Option<SimilarityInputs>,
}

/// Every fold network of one model against every fold network of the other, on the same
/// windows.
pub async fn compare(store: &Store, study: StudyId, pair: Pair) -> AppResult<Comparison> {
    let model = in_study(store, study, pair.model).await?;
    let other = in_study(store, study, pair.other).await?;
    if model.label_set != other.label_set {
        return Err(Invalid::new(
            "other",
            format!(
                "models of different label sets ({} and {}) do not decide between the same labels",
                model.label_set.name(),
                other.label_set.name()
            ),
        )
        .into());
    }
    let step = pair.step.unwrap_or(5);
    if !(1..=1000).contains(&step) {
        return Err(Invalid::new("step", "must be 1 to 1000").into());
    }
    let specs: Vec<DatasetSpec> = [&model, &other]
        .iter()
        .filter_map(|m| serde_json::from_value(m.spec.as_ref()?.0.clone()).ok())
        .collect();
    let inputs = pair.inputs.unwrap_or(SimilarityInputs::Test);
    let x = similarity_windows(
        store,
        study,
        &specs.iter().collect::<Vec<_>>(),
        step,
        inputs,
    )
    .await?;
    let (a, b) = (
        networks(store, &model, Networks::Folds).await?,
        networks(store, &other, Networks::Folds).await?,
    );
    let similarity = tokio::task::spawn_blocking(move || similarity(&a, &b, &x))
        .await
        .map_err(AppError::internal)?
        .map_err(AppError::internal)?;
    Ok(Comparison {
        model,
        other,
        inputs,
        step,
        similarity,
    })
}

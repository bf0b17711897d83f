//! Running a registered model: its ONNX file (exported from the network trained on
//! everybody, or as uploaded), its ONNX Runtime sessions, and its decisions on windows of
//! scene features under the bounds of every inference call.

use std::sync::Arc;

use super::models::{Networks, networks};
use super::{AppError, AppResult};
use crate::gaze::labels::LabelSet;
use crate::ids::{StudyId, UserId};
use crate::infer::target::{Decision, decide_all};
use crate::infer::{InferError, Loaded, Pools, Runtime};
use crate::learn::onnx::{self, Description};
use crate::store::Store;
use crate::store::models::{self, Model, ModelSource, NewModel};
use crate::study::Invalid;

/// What running a model needs: the store (for its weights), ONNX Runtime and the sessions.
#[derive(Clone, Copy)]
pub struct Inference<'a> {
    pub store: &'a Store,
    pub runtime: Runtime,
    pub pools: &'a Pools,
}

/// An uploaded ONNX file to register as a study's model.
pub struct External<'a> {
    pub study: StudyId,
    pub by: UserId,
    pub set: LabelSet,
    /// The name given; the file's name without `.onnx` when empty.
    pub name: &'a str,
    pub file_name: &'a str,
    pub bytes: Vec<u8>,
}

impl Inference<'_> {
    /// The model as an ONNX file: a trained model's network trained on everybody, exported
    /// with its standardisation inside; an external model's file as uploaded.
    pub async fn onnx(&self, model: &Model) -> AppResult<Vec<u8>> {
        if model.source.is_external() {
            return Ok(models::weights(self.store, model).await?);
        }
        let network = networks(self.store, model, Networks::Everybody)
            .await?
            .pop()
            .ok_or_else(|| AppError::internal("a model without networks"))?;
        let labels = model.label_set.names();
        let label_set = model.label_set.name();
        let provenance = serde_json::json!({
            "gazelab_model": model.id,
            "name": model.name,
            "study": model.study_id,
            "job": model.job_id,
            "run": model.run,
            "dataset": model.dataset_id,
            "dataset_spec": model.spec.as_ref().map(|j| &j.0),
            "config": model.config.as_ref().map(|j| &j.0),
            "trained_at": model.created_at,
            "network": "trained on every participant of the dataset (the cross-validation's folds are in the weights download)",
        });
        tokio::task::spawn_blocking(move || {
            onnx::export(
                &network,
                &Description {
                    labels: &labels,
                    label_set,
                    provenance: &provenance,
                },
            )
        })
        .await
        .map_err(AppError::internal)?
        .map_err(AppError::internal)
    }

    /// The model's sessions, loaded on first use and kept while the model is among the most
    /// recently used.
    pub async fn loaded(&self, model: &Model) -> AppResult<Arc<Loaded>> {
        // Say what to install before doing any work.
        self.runtime.environment()?;
        let key = &model.blob_sha256;
        if let Some(l) = self.pools.get(key)? {
            return Ok(l);
        }
        let bytes = self.onnx(model).await?;
        let runtime = self.runtime;
        let loaded = self
            .pools
            .call(Some(key), move |stop| Loaded::new(runtime, bytes, stop))
            .await?;
        Ok(self.pools.insert(key, loaded))
    }

    /// The decisions for windows `x` (one call, under the inference bounds).
    pub async fn decisions(
        &self,
        model: &Model,
        loaded: &Arc<Loaded>,
        x: Vec<f32>,
    ) -> AppResult<Vec<Decision>> {
        let (loaded, labels) = (loaded.clone(), model.label_set.names());
        Ok(self
            .pools
            .call(Some(&model.blob_sha256), move |stop| {
                let p = loaded.probabilities(&x, stop)?;
                Ok(decide_all(&labels, &p, &x))
            })
            .await?)
    }

    /// Checks an uploaded ONNX file against its label set (by running it on windows of
    /// zeros) and registers it in the study; its sessions stay loaded.
    pub async fn register(&self, external: External<'_>) -> AppResult<Model> {
        self.runtime.environment()?;
        let set = external.set;
        let declared = onnx::metadata(&external.bytes).map_err(|why| Invalid::new("file", why))?;
        if let Some((_, theirs)) = declared.iter().find(|(k, _)| k == "label_set")
            && theirs != set.name()
        {
            return Err(Invalid::new(
                "label_set",
                format!(
                    "the file says it was trained on {theirs}, not {}",
                    set.name()
                ),
            )
            .into());
        }
        let runtime = self.runtime;
        let ms = self.pools.bounds().call.as_millis();
        let bytes = external.bytes;
        // The session keeps the bytes to make more sessions; the row stores the same bytes.
        let loaded = self
            .pools
            .call(None, move |stop| Loaded::new(runtime, bytes, stop))
            .await
            .map_err(|e| match e {
                InferError::Model(why) => AppError::Invalid(Invalid::new("file", why)),
                InferError::TimedOut(_) => AppError::Invalid(Invalid::new(
                    "file",
                    format!("it did not answer two windows of zeros within {ms} ms"),
                )),
                other => other.into(),
            })?;
        if loaded.labels != set.count() {
            return Err(Invalid::new(
                "file",
                format!(
                    "the model gives {} probabilities per window; {} has {} labels ({})",
                    loaded.labels,
                    set.name(),
                    set.count(),
                    set.names().join(", ")
                ),
            )
            .into());
        }
        let name = match external.name {
            "" => external.file_name.trim_end_matches(".onnx"),
            n => n,
        };
        let new = NewModel {
            study: external.study,
            name: if name.is_empty() {
                "external model".into()
            } else {
                name.to_owned()
            },
            source: ModelSource::External,
            architecture: None,
            label_set: set,
            job: None,
            dataset: None,
            config: None,
            result: None,
            spec: None,
            folds: 0,
            by: Some(external.by),
        };
        let model = models::create(self.store, &new, loaded.bytes()).await?;
        self.pools.insert(&model.blob_sha256, loaded);
        Ok(model)
    }

    /// Deletes the model and drops its ONNX Runtime sessions.
    pub async fn remove(&self, model: &Model) -> AppResult<()> {
        models::delete(self.store, model.id).await?;
        self.pools.remove(&model.blob_sha256);
        Ok(())
    }
}

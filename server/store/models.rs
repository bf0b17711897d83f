//! The model registry's rows. A model's weights live in a blob; the row says what they are
//! (architecture, label set, fold count) and where they came from (job, run, dataset,
//! configuration, cross-validation results).

use super::Db;
use serde::Serialize;

use super::{Store, StoreError, StoreResult, blobs, now};
use crate::gaze::labels::LabelSet;
use crate::ids::{DatasetId, JobId, ModelId, StudyId, UserId};
use crate::learn::model::Architecture;

/// Where a registered model came from; the column's CHECK allows exactly these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, sqlx::Type, utoipa::ToSchema)]
#[sqlx(rename_all = "lowercase", type_name = "text")]
#[serde(rename_all = "lowercase")]
pub enum ModelSource {
    /// Trained here, with its folds' figures.
    Trained,
    /// An uploaded ONNX file.
    External,
}

impl ModelSource {
    pub fn is_external(self) -> bool {
        self == ModelSource::External
    }
}

crate::study::text_enum!(
    ModelSource,
    "source",
    Trained = "trained",
    External = "external"
);

/// The architecture column as stored: external models have none.
#[derive(sqlx::Type)]
#[sqlx(transparent)]
struct StoredArchitecture(Option<String>);

impl TryFrom<StoredArchitecture> for Option<Architecture> {
    type Error = String;
    fn try_from(stored: StoredArchitecture) -> Result<Self, String> {
        stored.0.map(Architecture::try_from).transpose()
    }
}

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Model {
    pub id: ModelId,
    pub study_id: StudyId,
    pub name: String,
    pub source: ModelSource,
    /// `lstm` or `transformer`; none for external models.
    #[sqlx(try_from = "StoredArchitecture")]
    pub architecture: Option<Architecture>,
    #[sqlx(try_from = "String")]
    pub label_set: LabelSet,
    pub job_id: Option<JobId>,
    pub run: Option<i64>,
    pub dataset_id: Option<DatasetId>,
    #[schema(value_type = Option<Object>)]
    pub config: Option<sqlx::types::Json<serde_json::Value>>,
    #[schema(value_type = Option<Object>)]
    pub result: Option<sqlx::types::Json<serde_json::Value>>,
    #[schema(value_type = Option<Object>)]
    pub spec: Option<sqlx::types::Json<serde_json::Value>>,
    pub folds: i64,
    #[serde(skip)]
    pub blob_sha256: String,
    pub created_at: i64,
}

const COLUMNS: &str =
    "id, study_id, name, source, architecture, label_set, job_id, run, dataset_id,
    config, result, spec, folds, blob_sha256, created_at";

/// What a new model row holds besides its weights.
#[derive(Debug, Clone)]
pub struct NewModel {
    pub study: StudyId,
    pub name: String,
    pub source: ModelSource,
    pub architecture: Option<Architecture>,
    pub label_set: LabelSet,
    pub job: Option<(JobId, i64)>,
    pub dataset: Option<DatasetId>,
    pub config: Option<serde_json::Value>,
    pub result: Option<serde_json::Value>,
    pub spec: Option<serde_json::Value>,
    pub folds: i64,
    pub by: Option<UserId>,
}

/// Stores the weights and the row together: the file is removed again when the row cannot
/// be written, so nothing half-registered stays behind.
pub async fn create(store: &Store, new: &NewModel, weights: &[u8]) -> StoreResult<Model> {
    let pending = store.blobs.pending_from(weights).await?;
    let stored = store.persist(pending).await?;
    let inserted = async {
        let mut tx = store.db.begin().await?;
        blobs::register(&mut tx, &stored).await?;
        let model: Model = crate::on_tx!(tx, |e| sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "INSERT INTO models (study_id, name, source, architecture, label_set, job_id, run,
                dataset_id, config, result, spec, folds, blob_sha256, created_by, created_at)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15) RETURNING {COLUMNS}"
        )))
        .bind(new.study)
        .bind(&new.name)
        .bind(new.source)
        .bind(new.architecture.map(Architecture::slug))
        .bind(new.label_set.name())
        .bind(new.job.map(|j| j.0))
        .bind(new.job.map(|j| j.1))
        .bind(new.dataset)
        .bind(new.config.as_ref().map(sqlx::types::Json))
        .bind(new.result.as_ref().map(sqlx::types::Json))
        .bind(new.spec.as_ref().map(sqlx::types::Json))
        .bind(new.folds)
        .bind(&stored.sha256)
        .bind(new.by)
        .bind(now())
        .fetch_one(e)
        .await)?;
        tx.commit().await?;
        Ok::<_, StoreError>(model)
    }
    .await;
    if inserted.is_err() {
        store.release(&stored).await;
    }
    inserted
}

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Model>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM models WHERE study_id = $1 ORDER BY id")
    ))
    .bind(study)
    .fetch_all(e)
    .await)?)
}

pub async fn get(db: &Db, id: ModelId) -> StoreResult<Model> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM models WHERE id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// The models a job has registered so far, by run: a resumed grid skips these.
pub async fn of_job(db: &Db, job: JobId) -> StoreResult<Vec<Model>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM models WHERE job_id = $1 ORDER BY run")
    ))
    .bind(job)
    .fetch_all(e)
    .await)?)
}

/// The model's weights file.
pub async fn weights(store: &Store, model: &Model) -> StoreResult<Vec<u8>> {
    Ok(store.blobs.read(&model.blob_sha256).await?)
}

pub async fn delete(store: &Store, id: ModelId) -> StoreResult<()> {
    super::delete_collecting(store, "DELETE FROM models WHERE id = $1", id.0).await
}

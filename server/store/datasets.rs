//! Saved training-set filters of a study.

use super::Db;
use serde::Serialize;

use super::{StoreResult, now};
use crate::ids::{DatasetId, StudyId};
use crate::learn::DatasetSpec;

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Dataset {
    pub id: DatasetId,
    pub study_id: StudyId,
    pub name: String,
    #[sqlx(json)]
    pub spec: DatasetSpec,
    pub created_at: i64,
}

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Dataset>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT id, study_id, name, spec, created_at FROM datasets WHERE study_id = $1 ORDER BY id",
    )
    .bind(study)
    .fetch_all(e)
    .await)?)
}

/// The dataset `id` of `study` (not found when it belongs to another study).
pub async fn get(db: &Db, study: StudyId, id: DatasetId) -> StoreResult<Dataset> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT id, study_id, name, spec, created_at FROM datasets WHERE id = $1 AND study_id = $2",
    )
    .bind(id)
    .bind(study)
    .fetch_one(e)
    .await)?)
}

pub async fn create(
    db: &Db,
    study: StudyId,
    name: &str,
    spec: &DatasetSpec,
) -> StoreResult<Dataset> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "INSERT INTO datasets (study_id, name, spec, created_at) VALUES ($1, $2, $3, $4)
         RETURNING id, study_id, name, spec, created_at",
    )
    .bind(study)
    .bind(name)
    .bind(sqlx::types::Json(spec))
    .bind(now())
    .fetch_one(e)
    .await)?)
}

pub async fn delete(db: &Db, study: StudyId, id: DatasetId) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM datasets WHERE id = $1 AND study_id = $2"
    )
    .bind(id)
    .bind(study)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    if done.rows_affected() == 0 {
        return Err(super::StoreError::NotFound);
    }
    Ok(())
}

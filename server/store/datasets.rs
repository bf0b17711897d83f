//! Saved training-set filters of a study.

use serde::Serialize;
use sqlx::SqlitePool;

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

pub async fn list(db: &SqlitePool, study: StudyId) -> StoreResult<Vec<Dataset>> {
    Ok(sqlx::query_as(
        "SELECT id, study_id, name, spec, created_at FROM datasets WHERE study_id = ? ORDER BY id",
    )
    .bind(study)
    .fetch_all(db)
    .await?)
}

/// The dataset `id` of `study` (not found when it belongs to another study).
pub async fn get(db: &SqlitePool, study: StudyId, id: DatasetId) -> StoreResult<Dataset> {
    Ok(sqlx::query_as(
        "SELECT id, study_id, name, spec, created_at FROM datasets WHERE id = ? AND study_id = ?",
    )
    .bind(id)
    .bind(study)
    .fetch_one(db)
    .await?)
}

pub async fn create(
    db: &SqlitePool,
    study: StudyId,
    name: &str,
    spec: &DatasetSpec,
) -> StoreResult<Dataset> {
    Ok(sqlx::query_as(
        "INSERT INTO datasets (study_id, name, spec, created_at) VALUES (?, ?, ?, ?)
         RETURNING id, study_id, name, spec, created_at",
    )
    .bind(study)
    .bind(name)
    .bind(sqlx::types::Json(spec))
    .bind(now())
    .fetch_one(db)
    .await?)
}

pub async fn delete(db: &SqlitePool, study: StudyId, id: DatasetId) -> StoreResult<()> {
    let done = sqlx::query("DELETE FROM datasets WHERE id = ? AND study_id = ?")
        .bind(id)
        .bind(study)
        .execute(db)
        .await?;
    if done.rows_affected() == 0 {
        return Err(super::StoreError::NotFound);
    }
    Ok(())
}

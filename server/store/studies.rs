//! Studies.

use super::Db;
use serde::Serialize;

use super::users::User;
use super::{Store, StoreError, StoreResult, now};
use crate::account::Role;
use crate::ids::StudyId;
use crate::study::StudyDraft;

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Study {
    pub id: StudyId,
    pub name: String,
    pub description: String,
    pub created_at: i64,
    pub participant_count: i64,
    pub video_count: i64,
}

const COLUMNS: &str = "s.id, s.name, s.description, s.created_at,
    (SELECT COUNT(*) FROM participants p WHERE p.study_id = s.id) AS participant_count,
    (SELECT COUNT(*) FROM videos v WHERE v.study_id = s.id) AS video_count";

/// The studies a user may see: all for an admin, else those they are a member of.
pub async fn list_for(db: &Db, user: &User) -> StoreResult<Vec<Study>> {
    let sql = if user.role == Role::Admin {
        format!("SELECT {COLUMNS} FROM studies s WHERE $1 IS NOT NULL ORDER BY s.name, s.id")
    } else {
        format!(
            "SELECT {COLUMNS} FROM studies s JOIN study_members m ON m.study_id = s.id
             WHERE m.user_id = $1 ORDER BY s.name, s.id"
        )
    };
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        sql
    ))
    .bind(user.id)
    .fetch_all(e)
    .await)?)
}

pub async fn get(db: &Db, id: StudyId) -> StoreResult<Study> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM studies s WHERE s.id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// Creates a study with its creator as the first member, in one transaction.
pub async fn create(db: &Db, draft: &StudyDraft, creator: &User) -> StoreResult<Study> {
    let mut tx = db.begin().await?;
    let id: StudyId = crate::on_tx!(tx, |e| {
        sqlx::query_scalar(
        "INSERT INTO studies (name, description, created_by, created_at) VALUES ($1, $2, $3, $4) RETURNING id",
    )
    .bind(&draft.name)
    .bind(&draft.description)
    .bind(creator.id)
    .bind(now())
    .fetch_one(e)
    .await
    })?;
    super::members::add_in(&mut tx, id, creator.id).await?;
    tx.commit().await?;
    get(db, id).await
}

pub async fn update(db: &Db, id: StudyId, draft: &StudyDraft) -> StoreResult<Study> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "UPDATE studies SET name = $1, description = $2 WHERE id = $3"
    )
    .bind(&draft.name)
    .bind(&draft.description)
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    get(db, id).await
}

/// Deletes the study with everything in it, and the files only it used.
pub async fn delete(store: &Store, id: StudyId) -> StoreResult<()> {
    super::delete_collecting(store, "DELETE FROM studies WHERE id = $1", id.0).await
}

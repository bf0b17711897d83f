//! Participants of a study.

use serde::Serialize;
use sqlx::sqlite::SqliteRow;
use sqlx::{FromRow, Row, SqlitePool};

use super::users::decode;
use super::{Store, StoreResult, now};
use crate::ids::{ParticipantId, StudyId};
use crate::study::{Group, ParticipantDraft, Sex};

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Participant {
    pub id: ParticipantId,
    pub study_id: StudyId,
    pub code: String,
    pub group: Group,
    pub age_years: Option<i64>,
    pub sex: Sex,
    pub notes: String,
    pub created_at: i64,
}

impl FromRow<'_, SqliteRow> for Participant {
    fn from_row(row: &SqliteRow) -> Result<Self, sqlx::Error> {
        Ok(Participant {
            id: row.try_get("id")?,
            study_id: row.try_get("study_id")?,
            code: row.try_get("code")?,
            group: decode(Group::parse(row.try_get("grp")?))?,
            age_years: row.try_get("age_years")?,
            sex: decode(Sex::parse(row.try_get("sex")?))?,
            notes: row.try_get("notes")?,
            created_at: row.try_get("created_at")?,
        })
    }
}

const COLUMNS: &str = "id, study_id, code, grp, age_years, sex, notes, created_at";

pub async fn list(db: &SqlitePool, study: StudyId) -> StoreResult<Vec<Participant>> {
    Ok(sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM participants WHERE study_id = ? ORDER BY CASE grp WHEN 'child' THEN 0 ELSE 1 END, code"
    )))
    .bind(study)
    .fetch_all(db)
    .await?)
}

pub async fn get(db: &SqlitePool, id: ParticipantId) -> StoreResult<Participant> {
    Ok(sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM participants WHERE id = ?"
    )))
    .bind(id)
    .fetch_one(db)
    .await?)
}

pub async fn create(
    db: &SqlitePool,
    study: StudyId,
    p: &ParticipantDraft,
) -> StoreResult<Participant> {
    Ok(sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "INSERT INTO participants (study_id, code, grp, age_years, sex, notes, created_at)
         VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING {COLUMNS}"
    )))
    .bind(study)
    .bind(&p.code)
    .bind(p.group.as_str())
    .bind(p.age_years)
    .bind(p.sex.as_str())
    .bind(&p.notes)
    .bind(now())
    .fetch_one(db)
    .await?)
}

pub async fn update(
    db: &SqlitePool,
    id: ParticipantId,
    p: &ParticipantDraft,
) -> StoreResult<Participant> {
    Ok(sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "UPDATE participants SET code = ?, grp = ?, age_years = ?, sex = ?, notes = ?
         WHERE id = ? RETURNING {COLUMNS}"
    )))
    .bind(&p.code)
    .bind(p.group.as_str())
    .bind(p.age_years)
    .bind(p.sex.as_str())
    .bind(&p.notes)
    .bind(id)
    .fetch_one(db)
    .await?)
}

/// Deletes the participant with their recordings, and files nothing else uses.
/// What deleting the participant also deletes: their recordings (with gaze and labels).
pub async fn dependents(db: &SqlitePool, id: ParticipantId) -> StoreResult<super::Dependents> {
    let recordings: i64 =
        sqlx::query_scalar("SELECT count(*) FROM recordings WHERE participant_id = ?")
            .bind(id)
            .fetch_one(db)
            .await?;
    Ok(super::Dependents::of(&[(
        recordings,
        "recording",
        "recordings",
    )]))
}

pub async fn delete(store: &Store, id: ParticipantId) -> StoreResult<()> {
    super::delete_collecting(store, "DELETE FROM participants WHERE id = ?", id).await
}

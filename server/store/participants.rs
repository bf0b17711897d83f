//! Participants of a study.

use super::Db;
use serde::Serialize;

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

crate::from_row!(Participant, |row| {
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
});

const COLUMNS: &str = "id, study_id, code, grp, age_years, sex, notes, created_at";

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Participant>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM participants WHERE study_id = $1 ORDER BY CASE grp WHEN 'child' THEN 0 ELSE 1 END, code"
    )))
    .bind(study)
    .fetch_all(e)
    .await
    })?)
}

pub async fn get(db: &Db, id: ParticipantId) -> StoreResult<Participant> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM participants WHERE id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn create(db: &Db, study: StudyId, p: &ParticipantDraft) -> StoreResult<Participant> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!(
            "INSERT INTO participants (study_id, code, grp, age_years, sex, notes, created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING {COLUMNS}"
        )
    ))
    .bind(study)
    .bind(&p.code)
    .bind(p.group.as_str())
    .bind(p.age_years)
    .bind(p.sex.as_str())
    .bind(&p.notes)
    .bind(now())
    .fetch_one(e)
    .await)?)
}

pub async fn update(db: &Db, id: ParticipantId, p: &ParticipantDraft) -> StoreResult<Participant> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!(
            "UPDATE participants SET code = $1, grp = $2, age_years = $3, sex = $4, notes = $5
         WHERE id = $6 RETURNING {COLUMNS}"
        )
    ))
    .bind(&p.code)
    .bind(p.group.as_str())
    .bind(p.age_years)
    .bind(p.sex.as_str())
    .bind(&p.notes)
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// Deletes the participant with their recordings, and files nothing else uses.
/// What deleting the participant also deletes: their recordings (with gaze and labels).
pub async fn dependents(db: &Db, id: ParticipantId) -> StoreResult<super::Dependents> {
    let recordings: i64 = crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT count(*) FROM recordings WHERE participant_id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?;
    Ok(super::Dependents::of(&[(
        recordings,
        "recording",
        "recordings",
    )]))
}

pub async fn delete(store: &Store, id: ParticipantId) -> StoreResult<()> {
    super::delete_collecting(store, "DELETE FROM participants WHERE id = $1", id.0).await
}

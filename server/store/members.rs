//! Who works on which study, and finding the study a row belongs to.

use super::Db;

use super::users::User;
use super::{StoreError, StoreResult, now};
use crate::ids::{ParticipantId, StudyId, UserId, VideoId};

pub async fn is_member(db: &Db, study: StudyId, user: UserId) -> StoreResult<bool> {
    let found: Option<i64> = crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT CAST(1 AS BIGINT) FROM study_members WHERE study_id = $1 AND user_id = $2"
    )
    .bind(study)
    .bind(user)
    .fetch_optional(e)
    .await)?;
    Ok(found.is_some())
}

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<User>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT u.id, u.email, u.role, u.created_at FROM users u
         JOIN study_members m ON m.user_id = u.id WHERE m.study_id = $1 ORDER BY u.email",
    )
    .bind(study)
    .fetch_all(e)
    .await)?)
}

pub async fn add(db: &Db, study: StudyId, user: UserId) -> StoreResult<()> {
    let mut conn = db.acquire().await?;
    add_in(&mut conn, study, user).await
}

pub(crate) async fn add_in(
    mut conn: &mut impl super::Linked,
    study: StudyId,
    user: UserId,
) -> StoreResult<()> {
    crate::on_tx!(conn, |e| {
        sqlx::query(
        "INSERT INTO study_members (study_id, user_id, added_at) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING",
    )
    .bind(study)
    .bind(user)
    .bind(now())
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    Ok(())
}

pub async fn remove(db: &Db, study: StudyId, user: UserId) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM study_members WHERE study_id = $1 AND user_id = $2"
    )
    .bind(study)
    .bind(user)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

pub async fn study_of_participant(db: &Db, id: ParticipantId) -> StoreResult<StudyId> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT study_id FROM participants WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn study_of_video(db: &Db, id: VideoId) -> StoreResult<StudyId> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT study_id FROM videos WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn study_of_recording(db: &Db, id: crate::ids::RecordingId) -> StoreResult<StudyId> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT study_id FROM recordings WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn study_of_questionnaire(
    db: &Db,
    id: crate::ids::QuestionnaireId,
) -> StoreResult<StudyId> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT study_id FROM questionnaires WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn study_of_job(db: &Db, id: crate::ids::JobId) -> StoreResult<StudyId> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT study_id FROM jobs WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn study_of_model(db: &Db, id: crate::ids::ModelId) -> StoreResult<StudyId> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT study_id FROM models WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

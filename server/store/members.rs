//! Who works on which study, and finding the study a row belongs to.

use sqlx::{SqliteConnection, SqlitePool};

use super::users::User;
use super::{StoreError, StoreResult, now};
use crate::ids::{ParticipantId, StudyId, UserId, VideoId};

pub async fn is_member(db: &SqlitePool, study: StudyId, user: UserId) -> StoreResult<bool> {
    let found: Option<i64> =
        sqlx::query_scalar("SELECT 1 FROM study_members WHERE study_id = ? AND user_id = ?")
            .bind(study)
            .bind(user)
            .fetch_optional(db)
            .await?;
    Ok(found.is_some())
}

pub async fn list(db: &SqlitePool, study: StudyId) -> StoreResult<Vec<User>> {
    Ok(sqlx::query_as(
        "SELECT u.id, u.email, u.role, u.created_at FROM users u
         JOIN study_members m ON m.user_id = u.id WHERE m.study_id = ? ORDER BY u.email",
    )
    .bind(study)
    .fetch_all(db)
    .await?)
}

pub async fn add(db: &SqlitePool, study: StudyId, user: UserId) -> StoreResult<()> {
    let mut conn = db.acquire().await?;
    add_in(&mut conn, study, user).await
}

pub(crate) async fn add_in(
    conn: &mut SqliteConnection,
    study: StudyId,
    user: UserId,
) -> StoreResult<()> {
    sqlx::query(
        "INSERT OR IGNORE INTO study_members (study_id, user_id, added_at) VALUES (?, ?, ?)",
    )
    .bind(study)
    .bind(user)
    .bind(now())
    .execute(conn)
    .await?;
    Ok(())
}

pub async fn remove(db: &SqlitePool, study: StudyId, user: UserId) -> StoreResult<()> {
    let done = sqlx::query("DELETE FROM study_members WHERE study_id = ? AND user_id = ?")
        .bind(study)
        .bind(user)
        .execute(db)
        .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

pub async fn study_of_participant(db: &SqlitePool, id: ParticipantId) -> StoreResult<StudyId> {
    Ok(
        sqlx::query_scalar("SELECT study_id FROM participants WHERE id = ?")
            .bind(id)
            .fetch_one(db)
            .await?,
    )
}

pub async fn study_of_video(db: &SqlitePool, id: VideoId) -> StoreResult<StudyId> {
    Ok(
        sqlx::query_scalar("SELECT study_id FROM videos WHERE id = ?")
            .bind(id)
            .fetch_one(db)
            .await?,
    )
}

pub async fn study_of_recording(
    db: &SqlitePool,
    id: crate::ids::RecordingId,
) -> StoreResult<StudyId> {
    Ok(
        sqlx::query_scalar("SELECT study_id FROM recordings WHERE id = ?")
            .bind(id)
            .fetch_one(db)
            .await?,
    )
}

pub async fn study_of_questionnaire(
    db: &SqlitePool,
    id: crate::ids::QuestionnaireId,
) -> StoreResult<StudyId> {
    Ok(
        sqlx::query_scalar("SELECT study_id FROM questionnaires WHERE id = ?")
            .bind(id)
            .fetch_one(db)
            .await?,
    )
}

pub async fn study_of_job(db: &SqlitePool, id: crate::ids::JobId) -> StoreResult<StudyId> {
    Ok(sqlx::query_scalar("SELECT study_id FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_one(db)
        .await?)
}

pub async fn study_of_model(db: &SqlitePool, id: crate::ids::ModelId) -> StoreResult<StudyId> {
    Ok(
        sqlx::query_scalar("SELECT study_id FROM models WHERE id = ?")
            .bind(id)
            .fetch_one(db)
            .await?,
    )
}

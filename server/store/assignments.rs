//! Who annotates which video (assignments), with their state and the manager's note.

use super::Db;
use serde::Serialize;

use super::{StoreError, StoreResult, now};
use crate::ids::{StudyId, UserId, VideoId};
use crate::study::AssignmentState;

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Assignment {
    pub study_id: StudyId,
    pub study: String,
    pub video_id: VideoId,
    pub video: String,
    pub user_id: UserId,
    pub email: String,
    #[sqlx(try_from = "String")]
    pub state: AssignmentState,
    pub note: String,
    pub assigned_at: i64,
    pub updated_at: i64,
}

const SELECT: &str = "SELECT v.study_id, s.name AS study, a.video_id, v.title AS video, a.user_id,
        u.email, a.state, a.note, a.assigned_at, a.updated_at
    FROM assignments a JOIN videos v ON v.id = a.video_id JOIN studies s ON s.id = v.study_id
    JOIN users u ON u.id = a.user_id";

/// The study's assignments to its members (a removed member's are left out), by video then
/// annotator.
pub async fn of_study(db: &Db, study: StudyId) -> StoreResult<Vec<Assignment>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!(
            "{SELECT} JOIN study_members m ON m.study_id = v.study_id AND m.user_id = a.user_id
         WHERE v.study_id = $1 ORDER BY v.title, v.id, u.email"
        )
    ))
    .bind(study)
    .fetch_all(e)
    .await)?)
}

/// `user`'s assignments in the studies they still belong to, unfinished ones first.
pub async fn of_user(db: &Db, user: UserId) -> StoreResult<Vec<Assignment>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "{SELECT} JOIN study_members m ON m.study_id = v.study_id AND m.user_id = a.user_id
         WHERE a.user_id = $1
         ORDER BY CASE a.state WHEN 'in_progress' THEN 0 WHEN 'to_do' THEN 1 WHEN 'done' THEN 2 ELSE 3 END,
                  s.name, v.title, v.id"
    )))
    .bind(user)
    .fetch_all(e)
    .await
    })?)
}

pub async fn get(db: &Db, video: VideoId, user: UserId) -> StoreResult<Assignment> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE a.video_id = $1 AND a.user_id = $2")
    ))
    .bind(video)
    .bind(user)
    .fetch_one(e)
    .await)?)
}

/// Assigns the video to `user` (to do), or, when it is theirs already, changes the note.
pub async fn assign(
    db: &Db,
    video: VideoId,
    user: UserId,
    note: &str,
    by: UserId,
) -> StoreResult<Assignment> {
    let t = now();
    crate::on_db!(db, |e| {
        sqlx::query(
        "INSERT INTO assignments (video_id, user_id, state, note, assigned_by, assigned_at, updated_at)
         VALUES ($1, $2, 'to_do', $3, $4, $5, $6)
         ON CONFLICT (video_id, user_id) DO UPDATE SET note = excluded.note, updated_at = excluded.updated_at",
    )
    .bind(video)
    .bind(user)
    .bind(note)
    .bind(by)
    .bind(t)
    .bind(t)
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    get(db, video, user).await
}

/// Changes the state and/or the note.
pub async fn update(
    db: &Db,
    video: VideoId,
    user: UserId,
    state: Option<AssignmentState>,
    note: Option<&str>,
) -> StoreResult<Assignment> {
    let done = crate::on_db!(db, |e| {
        sqlx::query(
        "UPDATE assignments SET state = coalesce($1, state), note = coalesce($2, note), updated_at = $3
         WHERE video_id = $4 AND user_id = $5",
    )
    .bind(state.map(AssignmentState::as_str))
    .bind(note)
    .bind(now())
    .bind(video)
    .bind(user)
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    get(db, video, user).await
}

/// Takes the assignment back (the annotation they made is kept).
pub async fn remove(db: &Db, video: VideoId, user: UserId) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM assignments WHERE video_id = $1 AND user_id = $2"
    )
    .bind(video)
    .bind(user)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

//! Scene documents, versioned for optimistic concurrency.

use sqlx::SqlitePool;

use super::{StoreError, StoreResult, now};
use crate::ids::{UserId, VideoId};
use crate::scene::Scene;

/// The stored scene and its version; a video never annotated has the empty scene, version 0.
pub async fn get(db: &SqlitePool, video: VideoId) -> StoreResult<(i64, Scene)> {
    let row: Option<(i64, sqlx::types::Json<Scene>)> =
        sqlx::query_as("SELECT version, document FROM scenes WHERE video_id = ?")
            .bind(video)
            .fetch_optional(db)
            .await?;
    Ok(row.map_or((0, Scene::default()), |(v, d)| (v, d.0)))
}

/// The answer to an edit of `expected` when the stored scene is at `current`.
pub fn stale(current: i64, expected: i64) -> StoreError {
    StoreError::Stale(format!(
        "the scene was changed by someone else (version {current}, you edited version {expected}); reload it and apply your change again"
    ))
}

/// Saves `scene` if the stored version is still `expected`; answers the new version.
pub async fn put(
    db: &SqlitePool,
    video: VideoId,
    expected: i64,
    scene: &Scene,
    by: UserId,
) -> StoreResult<i64> {
    let mut tx = db.begin_with("BEGIN IMMEDIATE").await?;
    let current: i64 = sqlx::query_scalar("SELECT version FROM scenes WHERE video_id = ?")
        .bind(video)
        .fetch_optional(&mut *tx)
        .await?
        .unwrap_or(0);
    if current != expected {
        return Err(stale(current, expected));
    }
    let version = current + 1;
    sqlx::query(
        "INSERT INTO scenes (video_id, version, document, updated_by, updated_at) VALUES (?, ?, ?, ?, ?)
         ON CONFLICT (video_id) DO UPDATE SET version = excluded.version, document = excluded.document,
             updated_by = excluded.updated_by, updated_at = excluded.updated_at",
    )
    .bind(video)
    .bind(version)
    .bind(sqlx::types::Json(scene))
    .bind(by)
    .bind(now())
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(version)
}

//! Scene documents, versioned for optimistic concurrency, with every saved version kept
//! (`scene_versions`): a save never destroys the work before it.

use serde::Serialize;
use sqlx::{Sqlite, SqlitePool, Transaction};

use super::{StoreError, StoreResult, now};
use crate::ids::{UserId, VideoId};
use crate::scene::Scene;

/// How a version came to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SaveKind {
    /// The annotator page's small edits, kept one version per minute of editing.
    Autosave,
    /// A whole scene sent (`PUT`).
    Save,
    /// A CVAT export read in.
    Import,
    /// An earlier version made current again.
    Restore,
}

impl SaveKind {
    pub fn as_str(self) -> &'static str {
        match self {
            SaveKind::Autosave => "autosave",
            SaveKind::Save => "save",
            SaveKind::Import => "import",
            SaveKind::Restore => "restore",
        }
    }
}

/// How long an autosave version keeps absorbing the same annotator's next edits.
const AUTOSAVE_WINDOW_S: i64 = 60;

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
    kind: SaveKind,
) -> StoreResult<i64> {
    let mut tx = db.begin_with("BEGIN IMMEDIATE").await?;
    let current = current_version(&mut tx, video).await?;
    if current != expected {
        return Err(stale(current, expected));
    }
    let version = write(&mut tx, video, current, scene, by, kind).await?;
    tx.commit().await?;
    Ok(version)
}

/// Makes an earlier version current again, as a new version (nothing is rewritten).
pub async fn restore(
    db: &SqlitePool,
    video: VideoId,
    version: i64,
    by: UserId,
) -> StoreResult<(i64, Scene)> {
    let mut tx = db.begin_with("BEGIN IMMEDIATE").await?;
    let scene: sqlx::types::Json<Scene> = sqlx::query_scalar(
        "SELECT document FROM scene_versions WHERE video_id = ? AND version = ?",
    )
    .bind(video)
    .bind(version)
    .fetch_optional(&mut *tx)
    .await?
    .ok_or(StoreError::NotFound)?;
    let current = current_version(&mut tx, video).await?;
    let new = write(&mut tx, video, current, &scene.0, by, SaveKind::Restore).await?;
    tx.commit().await?;
    Ok((new, scene.0))
}

async fn current_version(tx: &mut Transaction<'_, Sqlite>, video: VideoId) -> StoreResult<i64> {
    Ok(
        sqlx::query_scalar("SELECT version FROM scenes WHERE video_id = ?")
            .bind(video)
            .fetch_optional(&mut **tx)
            .await?
            .unwrap_or(0),
    )
}

/// Writes `scene` as the version after `current`, and into the history: a new version, or,
/// for an autosave within a minute of the same annotator's last one, that one brought up
/// to date.
async fn write(
    tx: &mut Transaction<'_, Sqlite>,
    video: VideoId,
    current: i64,
    scene: &Scene,
    by: UserId,
    kind: SaveKind,
) -> StoreResult<i64> {
    let (version, t) = (current + 1, now());
    let document = sqlx::types::Json(scene);
    sqlx::query(
        "INSERT INTO scenes (video_id, version, document, updated_by, updated_at) VALUES (?, ?, ?, ?, ?)
         ON CONFLICT (video_id) DO UPDATE SET version = excluded.version, document = excluded.document,
             updated_by = excluded.updated_by, updated_at = excluded.updated_at",
    )
    .bind(video)
    .bind(version)
    .bind(document)
    .bind(by)
    .bind(t)
    .execute(&mut **tx)
    .await?;
    let keyframes: i64 = scene.tracks.iter().map(|t| t.keyframes.len() as i64).sum();
    let absorbed = if kind == SaveKind::Autosave {
        sqlx::query(
            "UPDATE scene_versions SET version = ?, document = ?, keyframes = ?, saved_at = ?
             WHERE video_id = ? AND version = ? AND kind = 'autosave' AND saved_by = ? AND started_at > ?",
        )
        .bind(version)
        .bind(document)
        .bind(keyframes)
        .bind(t)
        .bind(video)
        .bind(current)
        .bind(by)
        .bind(t - AUTOSAVE_WINDOW_S)
        .execute(&mut **tx)
        .await?
        .rows_affected()
            == 1
    } else {
        false
    };
    if !absorbed {
        sqlx::query(
            "INSERT INTO scene_versions (video_id, version, document, kind, keyframes, saved_by, started_at, saved_at)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(video)
        .bind(version)
        .bind(document)
        .bind(kind.as_str())
        .bind(keyframes)
        .bind(by)
        .bind(t)
        .bind(t)
        .execute(&mut **tx)
        .await?;
    }
    Ok(version)
}

/// One kept version of a scene, as the history lists it.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct SceneVersion {
    pub version: i64,
    /// `autosave`, `save`, `import` or `restore`.
    pub kind: String,
    /// Box keyframes over every track.
    pub keyframes: i64,
    /// The e-mail address of who saved it (none once the account is gone).
    pub saved_by: Option<String>,
    pub saved_at: i64,
}

/// The kept versions, newest first.
pub async fn versions(db: &SqlitePool, video: VideoId) -> StoreResult<Vec<SceneVersion>> {
    Ok(sqlx::query_as(
        "SELECT v.version, v.kind, v.keyframes, u.email AS saved_by, v.saved_at
         FROM scene_versions v LEFT JOIN users u ON u.id = v.saved_by
         WHERE v.video_id = ? ORDER BY v.version DESC",
    )
    .bind(video)
    .fetch_all(db)
    .await?)
}

/// A kept version's scene.
pub async fn version(db: &SqlitePool, video: VideoId, version: i64) -> StoreResult<Scene> {
    let scene: Option<sqlx::types::Json<Scene>> = sqlx::query_scalar(
        "SELECT document FROM scene_versions WHERE video_id = ? AND version = ?",
    )
    .bind(video)
    .bind(version)
    .fetch_optional(db)
    .await?;
    Ok(scene.ok_or(StoreError::NotFound)?.0)
}

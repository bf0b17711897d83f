//! Stimulus videos and the file each one plays from.

use super::Db;
use serde::Serialize;

use super::blobs::{self, Stored};
use super::users::decode;
use super::{Store, StoreResult, now};
use crate::ids::{StudyId, VideoId};
use crate::study::{VideoDraft, VideoKind};

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Video {
    pub id: VideoId,
    pub study_id: StudyId,
    pub title: String,
    pub kind: VideoKind,
    /// SHA-256 of the file: its name in the data folder.
    pub sha256: String,
    pub content_type: String,
    /// The name the file had on the uploader's machine, for display only.
    pub original_name: String,
    pub size_bytes: i64,
    pub width: i64,
    pub height: i64,
    pub fps: f64,
    pub frame_count: i64,
    pub duration_s: f64,
    pub created_at: i64,
}

crate::from_row!(Video, |row| {
    let fps: f64 = row.try_get("fps")?;
    let frame_count: i64 = row.try_get("frame_count")?;
    Ok(Video {
        id: row.try_get("id")?,
        study_id: row.try_get("study_id")?,
        title: row.try_get("title")?,
        kind: decode(VideoKind::parse(row.try_get("kind")?))?,
        sha256: row.try_get("blob_sha256")?,
        content_type: row.try_get("content_type")?,
        original_name: row.try_get("original_name")?,
        size_bytes: row.try_get("size_bytes")?,
        width: row.try_get("width")?,
        height: row.try_get("height")?,
        fps,
        frame_count,
        duration_s: frame_count as f64 / fps,
        created_at: row.try_get("created_at")?,
    })
});

const COLUMNS: &str =
    "id, study_id, title, kind, blob_sha256, content_type, original_name, size_bytes,
    width, height, fps, frame_count, created_at";

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Video>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM videos WHERE study_id = $1 ORDER BY title, id")
    ))
    .bind(study)
    .fetch_all(e)
    .await)?)
}

pub async fn get(db: &Db, id: VideoId) -> StoreResult<Video> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM videos WHERE id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// Records a video whose file is already stored. On failure the caller discards the file.
pub async fn create(
    db: &Db,
    study: StudyId,
    draft: &VideoDraft,
    file: &Stored,
    content_type: &str,
    original_name: &str,
) -> StoreResult<Video> {
    let mut tx = db.begin().await?;
    blobs::register(&mut tx, file).await?;
    let video = crate::on_tx!(tx, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "INSERT INTO videos (study_id, title, kind, blob_sha256, content_type, original_name, size_bytes,
                             width, height, fps, frame_count, created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12) RETURNING {COLUMNS}"
    )))
    .bind(study)
    .bind(&draft.title)
    .bind(draft.kind.as_str())
    .bind(&file.sha256)
    .bind(content_type)
    .bind(original_name)
    .bind(file.size as i64)
    .bind(draft.width)
    .bind(draft.height)
    .bind(draft.fps)
    .bind(draft.frame_count)
    .bind(now())
    .fetch_one(e)
    .await
    })?;
    tx.commit().await?;
    Ok(video)
}

pub async fn update(db: &Db, id: VideoId, draft: &VideoDraft) -> StoreResult<Video> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "UPDATE videos SET title = $1, kind = $2, width = $3, height = $4, fps = $5, frame_count = $6
         WHERE id = $7 RETURNING {COLUMNS}"
    )))
    .bind(&draft.title)
    .bind(draft.kind.as_str())
    .bind(draft.width)
    .bind(draft.height)
    .bind(draft.fps)
    .bind(draft.frame_count)
    .bind(id)
    .fetch_one(e)
    .await
    })?)
}

/// Deletes the video, and its file when no other video uses the same content.
/// What deleting the video also deletes: its recordings (with their gaze and labels) and
/// its annotations with their kept versions.
pub async fn dependents(db: &Db, id: VideoId) -> StoreResult<super::Dependents> {
    let (recordings, versions, keyframes): (i64, i64, i64) =
        crate::on_db!(db, |e| sqlx::query_as(
            "SELECT (SELECT count(*) FROM recordings WHERE video_id = $1),
                (SELECT count(*) FROM scene_versions WHERE video_id = $1),
                CAST(coalesce((SELECT sum(v.keyframes) FROM annotations a
                          JOIN scene_versions v ON v.video_id = a.video_id AND v.version = a.version
                          WHERE a.video_id = $1), 0) AS BIGINT)",
        )
        .bind(id)
        .fetch_one(e)
        .await)?;
    Ok(super::Dependents::of(&[
        (recordings, "recording", "recordings"),
        (keyframes, "annotated keyframe", "annotated keyframes"),
        (
            versions,
            "saved annotation version",
            "saved annotation versions",
        ),
    ]))
}

pub async fn delete(store: &Store, id: VideoId) -> StoreResult<()> {
    super::delete_collecting(store, "DELETE FROM videos WHERE id = $1", id.0).await
}

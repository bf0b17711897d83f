//! EyeLink recordings and their per-frame gaze.

use super::Db;
use serde::Serialize;
use sqlx::QueryBuilder;

use super::blobs::{self, Stored};
use super::{Store, StoreResult, now};
use crate::eyelink::Format;
use crate::gaze::EyeChoice;
use crate::gaze::{Gap, GazeFrame};
use crate::ids::{ParticipantId, RecordingId, StudyId, VideoId};
use crate::study::Group;

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Recording {
    pub id: RecordingId,
    pub study_id: StudyId,
    pub participant_id: ParticipantId,
    /// The participant's pseudonymous code.
    pub participant_code: String,
    #[sqlx(try_from = "String")]
    pub participant_group: Group,
    pub video_id: VideoId,
    pub video_title: String,
    #[sqlx(rename = "blob_sha256")]
    pub sha256: String,
    pub original_name: String,
    #[sqlx(try_from = "String")]
    pub format: Format,
    /// Which START … END block of the file (0-based).
    pub block_index: i64,
    pub tracker: Option<String>,
    pub rate_hz: f64,
    /// Eyes recorded: L, R or LR.
    pub eyes: String,
    /// left, right or average.
    #[sqlx(try_from = "String")]
    pub eye_used: EyeChoice,
    pub onset_time: f64,
    pub onset_source: String,
    /// Where the block began (its START), on the tracker's clock like `onset_time`; none
    /// for recordings imported before it was kept.
    pub block_start_time: Option<f64>,
    /// The import settings, so a figure always says which rule produced it.
    #[schema(value_type = Object)]
    pub settings_json: String,
    pub samples: i64,
    pub missing_samples: i64,
    pub blinks: i64,
    pub validation_avg_deg: Option<f64>,
    pub validation_max_deg: Option<f64>,
    pub frame_count: i64,
    pub valid_frames: i64,
    pub created_at: i64,
    /// The screen's width and the width the video was shown at, in screen pixels (unknown
    /// for recordings imported before they were kept).
    pub screen_width_px: Option<f64>,
    pub shown_width_px: Option<f64>,
    /// Dropped samples inside the video (`None`: imported before they were looked for).
    #[sqlx(json(nullable))]
    #[serde(rename = "gaps")]
    pub gaps_json: Option<Vec<Gap>>,
}

impl Recording {
    /// The dropped-sample gaps' count, samples and longest duration (ms); `None` when
    /// the recording was imported before gaps were looked for.
    pub fn gap_summary(&self) -> Option<(usize, usize, f64)> {
        self.gaps_json.as_ref().map(|gaps| {
            let drops = gaps.iter().filter(|g| !g.end);
            (
                drops.clone().count(),
                drops.clone().map(|g| g.samples).sum(),
                drops.map(|g| g.duration_ms).fold(0.0, f64::max),
            )
        })
    }

    /// The dropped-sample gaps alone (not the end of the data).
    pub fn drops(&self) -> Vec<Gap> {
        self.gaps_json
            .iter()
            .flatten()
            .filter(|g| !g.end)
            .copied()
            .collect()
    }

    /// Where the samples stop before the video does: (at, missing) in ms.
    pub fn data_end(&self) -> Option<(f64, f64)> {
        self.gaps_json
            .iter()
            .flatten()
            .find(|g| g.end)
            .map(|g| (g.at_ms, g.duration_ms))
    }

    pub fn valid_share(&self) -> f64 {
        self.valid_frames as f64 / self.frame_count.max(1) as f64
    }

    pub fn missing_sample_share(&self) -> f64 {
        self.missing_samples as f64 / self.samples.max(1) as f64
    }
}

/// A recording ready to be stored, with its frames.
#[derive(Debug, Clone)]
pub struct NewRecording {
    pub participant_id: ParticipantId,
    pub video_id: VideoId,
    pub original_name: String,
    pub format: Format,
    pub block_index: i64,
    pub tracker: Option<String>,
    pub rate_hz: f64,
    pub eyes: &'static str,
    pub eye_used: EyeChoice,
    pub onset_time: f64,
    pub onset_source: String,
    pub block_start_time: f64,
    pub settings_json: String,
    /// The file's [`crate::eyelink::Recording::content_digest`].
    pub content_sha256: String,
    pub samples: i64,
    pub missing_samples: i64,
    pub blinks: i64,
    pub validation: Option<(f64, f64)>,
    pub screen_width_px: f64,
    pub shown_width_px: f64,
    pub frames: Vec<GazeFrame>,
    pub gaps: Vec<Gap>,
}

const SELECT: &str = "SELECT r.id, r.study_id, r.participant_id, p.code AS participant_code, p.grp AS participant_group,
    r.video_id, v.title AS video_title, r.blob_sha256, r.original_name, r.format, r.block_index, r.tracker, r.rate_hz,
    r.eyes, r.eye_used, r.onset_time, r.onset_source, r.block_start_time, r.settings_json, r.samples, r.missing_samples, r.blinks,
    r.validation_avg_deg, r.validation_max_deg, r.frame_count, r.valid_frames, r.created_at,
    r.screen_width_px, r.shown_width_px, r.gaps_json
    FROM recordings r JOIN participants p ON p.id = r.participant_id JOIN videos v ON v.id = r.video_id";

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Recording>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE r.study_id = $1 ORDER BY p.grp DESC, p.code, v.title, r.id")
    ))
    .bind(study)
    .fetch_all(e)
    .await)?)
}

pub async fn get(db: &Db, id: RecordingId) -> StoreResult<Recording> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE r.id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// Recordings already made from this file in the study.
/// The study's recordings whose file held the same samples and events (see
/// [`NewRecording::content_sha256`]), whatever its bytes.
pub async fn from_content(db: &Db, study: StudyId, digest: &str) -> StoreResult<Vec<RecordingId>> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT id FROM recordings WHERE study_id = $1 AND content_sha256 = $2 ORDER BY id",
    )
    .bind(study)
    .bind(digest)
    .fetch_all(e)
    .await)?)
}

pub async fn from_file(db: &Db, study: StudyId, sha256: &str) -> StoreResult<Vec<RecordingId>> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT id FROM recordings WHERE study_id = $1 AND blob_sha256 = $2 ORDER BY id",
    )
    .bind(study)
    .bind(sha256)
    .fetch_all(e)
    .await)?)
}

/// Stores all recordings of one file and their frames in one transaction.
pub async fn create(
    db: &Db,
    study: StudyId,
    file: &Stored,
    new: &[NewRecording],
) -> StoreResult<Vec<RecordingId>> {
    let mut tx = db.begin().await?;
    blobs::register(&mut tx, file).await?;
    let mut ids = Vec::with_capacity(new.len());
    for r in new {
        let valid = r.frames.iter().filter(|f| f.x.is_some()).count() as i64;
        let id: RecordingId = crate::on_tx!(tx, |e| {
            sqlx::query_scalar(
            "INSERT INTO recordings (study_id, participant_id, video_id, blob_sha256, original_name, format, block_index,
                tracker, rate_hz, eyes, eye_used, onset_time, onset_source, settings_json, samples, missing_samples,
                blinks, validation_avg_deg, validation_max_deg, frame_count, valid_frames, created_at, screen_width_px, shown_width_px,
                gaps_json, block_start_time, content_sha256)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19, $20, $21, $22, $23, $24, $25, $26, $27) RETURNING id",
        )
        .bind(study)
        .bind(r.participant_id)
        .bind(r.video_id)
        .bind(&file.sha256)
        .bind(&r.original_name)
        .bind(r.format.as_str())
        .bind(r.block_index)
        .bind(&r.tracker)
        .bind(r.rate_hz)
        .bind(r.eyes)
        .bind(r.eye_used.as_str())
        .bind(r.onset_time)
        .bind(&r.onset_source)
        .bind(&r.settings_json)
        .bind(r.samples)
        .bind(r.missing_samples)
        .bind(r.blinks)
        .bind(r.validation.map(|v| v.0))
        .bind(r.validation.map(|v| v.1))
        .bind(r.frames.len() as i64)
        .bind(valid)
        .bind(now())
        .bind(r.screen_width_px)
        .bind(r.shown_width_px)
        .bind(sqlx::types::Json(&r.gaps))
        .bind(r.block_start_time)
        .bind(&r.content_sha256)
        .fetch_one(e)
        .await
        })?;
        // SQLite allows 32,766 bound values (PostgreSQL 65,535); 5 per frame, so insert in
        // chunks.
        for (chunk_no, chunk) in r.frames.chunks(5_000).enumerate() {
            crate::on_tx!(tx, |e| {
                let mut q = QueryBuilder::new(
                    "INSERT INTO gaze_frames (recording_id, frame, x, y, valid) ",
                );
                q.push_values(chunk.iter().enumerate(), |mut row, (i, f)| {
                    row.push_bind(id)
                        .push_bind((chunk_no * 5_000 + i) as i64)
                        .push_bind(f.x)
                        .push_bind(f.y)
                        .push_bind(f.valid);
                });
                q.build().execute(e).await.map(super::Done::from)
            })?;
        }
        ids.push(id);
    }
    tx.commit().await?;
    Ok(ids)
}

pub async fn frames(db: &Db, id: RecordingId) -> StoreResult<Vec<GazeFrame>> {
    let rows: Vec<(Option<f32>, Option<f32>, f32)> = crate::on_db!(db, |e| sqlx::query_as(
        "SELECT x, y, valid FROM gaze_frames WHERE recording_id = $1 ORDER BY frame"
    )
    .bind(id)
    .fetch_all(e)
    .await)?;
    Ok(rows
        .into_iter()
        .map(|(x, y, valid)| GazeFrame { x, y, valid })
        .collect())
}

pub async fn delete(store: &Store, id: RecordingId) -> StoreResult<()> {
    super::delete_collecting(store, "DELETE FROM recordings WHERE id = $1", id.0).await
}

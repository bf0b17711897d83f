//! Importing an EyeLink file into a study: parse it, find each block's video onset, turn
//! samples into per-frame gaze, and store the file and the recordings together. Shared by
//! the API, the upload page and `gazelab import`.

use serde::{Deserialize, Serialize};

use crate::eyelink::{self, Format, ParseError};
use crate::gaze::frames::resolve_eye;
use crate::gaze::{EyeChoice, FrameOptions, OnsetRule, Screen, find_onset, gaze_frames};
use crate::ids::{ParticipantId, RecordingId, StudyId};
use crate::store::blobs::Pending;
use crate::store::recordings::{self, NewRecording};
use crate::store::videos::Video;
use crate::store::{Store, StoreError};
use crate::study::Invalid;

/// How a file becomes frames; stored with every recording it produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default)]
pub struct ImportSettings {
    pub onset: OnsetRule,
    pub eye: EyeChoice,
    /// A frame with a smaller share of valid samples is missing.
    pub min_valid: f64,
    /// The screen, when the file has no `DISPLAY_COORDS`.
    pub screen: Option<Screen>,
    /// Where the video was shown on the screen (default: the whole screen).
    pub video_rect: Option<Screen>,
}

impl Default for ImportSettings {
    fn default() -> Self {
        ImportSettings {
            onset: OnsetRule::default(),
            eye: EyeChoice::Best,
            min_valid: 0.5,
            screen: None,
            video_rect: None,
        }
    }
}

impl ImportSettings {
    pub fn validate(&self) -> Result<(), Invalid> {
        if !(0.0..=1.0).contains(&self.min_valid) {
            return Err(Invalid::new("min_valid", "must be a share between 0 and 1"));
        }
        if self.onset.patterns.iter().any(|p| p.trim().is_empty()) {
            return Err(Invalid::new("onset", "patterns must not be empty"));
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{0}")]
    Parse(#[from] ParseError),
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error("this file was already imported into the study")]
    Duplicate(Vec<RecordingId>),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// What an import made.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Imported {
    pub recordings: Vec<RecordingId>,
    /// Blocks of the file that were not mapped to a video (0-based).
    pub blocks_ignored: Vec<usize>,
}

/// Parses `bytes` and plans one recording per video: the blocks that have a video onset,
/// in order, map to `videos` in order. Pure.
pub fn plan(
    bytes: &[u8],
    participant: ParticipantId,
    videos: &[Video],
    settings: &ImportSettings,
    original_name: &str,
) -> Result<(Vec<NewRecording>, Vec<usize>), IngestError> {
    settings.validate()?;
    if videos.is_empty() {
        return Err(
            Invalid::new("video", "is required: name the video(s) the file recorded").into(),
        );
    }
    let rec = eyelink::parse(bytes)?;
    let coords = settings
        .screen
        .or_else(|| rec.display_coords.or(rec.gaze_coords).map(Screen::from_coords))
        .ok_or_else(|| {
            Invalid::new(
                "screen",
                "is unknown: the file has no DISPLAY_COORDS or GAZE_COORDS message; give it in the settings",
            )
        })?;
    let with_onset: Vec<(usize, crate::gaze::Onset)> = rec
        .blocks
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            find_onset(b, &rec.messages, &settings.onset, videos[0].fps).map(|o| (i, o))
        })
        .collect();
    if with_onset.len() < videos.len() {
        return Err(Invalid::new(
            "video",
            format!(
                "{} video(s) given, but {} of the file's {} block(s) have a video onset (looked for messages starting with {}{})",
                videos.len(),
                with_onset.len(),
                rec.blocks.len(),
                settings.onset.patterns.iter().map(|p| format!("'{}'", p.trim())).collect::<Vec<_>>().join(", "),
                if settings.onset.fallback_offset_ms.is_some() { ", or a block start plus the offset" } else { "" },
            ),
        )
        .into());
    }
    let settings_json = serde_json::to_string(settings).expect("settings serialise");
    let mut planned = Vec::new();
    for ((index, _), video) in with_onset.iter().zip(videos) {
        let block = &rec.blocks[*index];
        if block.href {
            return Err(Invalid::new(
                "file",
                "the samples are HREF (head-referenced), not screen pixels; export GAZE samples",
            )
            .into());
        }
        // The onset depends on the video's frame rate when it comes from VFRAME messages.
        let onset = find_onset(block, &rec.messages, &settings.onset, video.fps)
            .expect("the block had an onset");
        let eye = resolve_eye(block, settings.eye, &rec.validations);
        let opts = FrameOptions {
            fps: video.fps,
            frame_count: video.frame_count as usize,
            eye,
            min_valid: settings.min_valid,
            screen: coords,
            video_rect: settings.video_rect.unwrap_or(coords),
            video_width: video.width as f64,
            video_height: video.height as f64,
        };
        let frames = gaze_frames(block, onset.sample, eye, &opts);
        let wanted = match eye {
            EyeChoice::Left => Some(eyelink::Eye::Left),
            EyeChoice::Right => Some(eyelink::Eye::Right),
            _ => None,
        };
        let validation = eyelink::latest_validation(&rec.validations, wanted, block.start);
        planned.push(NewRecording {
            participant_id: participant,
            video_id: video.id,
            original_name: original_name.to_owned(),
            format: match rec.format {
                Format::Asc => "asc",
                Format::SampleReport => "sample_report",
            },
            block_index: *index as i64,
            tracker: rec.tracker.clone(),
            rate_hz: block.rate_hz,
            eyes: block.eyes(),
            eye_used: match eye {
                EyeChoice::Left => "left",
                EyeChoice::Right => "right",
                _ => "average",
            },
            onset_time: onset.time,
            onset_source: onset.source,
            settings_json: settings_json.clone(),
            samples: block.samples() as i64,
            missing_samples: block.missing() as i64,
            blinks: block.blinks.len() as i64,
            validation: validation.map(|v| (v.avg_deg, v.max_deg)),
            frames,
        });
    }
    let used: Vec<usize> = with_onset
        .iter()
        .take(videos.len())
        .map(|(i, _)| *i)
        .collect();
    let ignored = (0..rec.blocks.len())
        .filter(|i| !used.contains(i))
        .collect();
    Ok((planned, ignored))
}

/// Imports an uploaded file (still in `tmp/`): refuses a file already in the study, parses
/// off the async threads, then stores file and rows; on any failure nothing remains.
pub async fn import(
    store: &Store,
    study: StudyId,
    participant: ParticipantId,
    videos: Vec<Video>,
    file: Pending,
    original_name: &str,
    settings: ImportSettings,
) -> Result<Imported, IngestError> {
    let existing = recordings::from_file(&store.db, study, &file.sha256).await?;
    if !existing.is_empty() {
        return Err(IngestError::Duplicate(existing));
    }
    let path = file.path().to_owned();
    let name = original_name.to_owned();
    let (planned, blocks_ignored) = tokio::task::spawn_blocking(move || {
        let bytes = std::fs::read(path).map_err(StoreError::Io)?;
        plan(&bytes, participant, &videos, &settings, &name)
    })
    .await
    .map_err(|e| StoreError::Io(std::io::Error::other(e.to_string())))??;
    let stored = store.blobs.persist(file).await.map_err(StoreError::Io)?;
    match recordings::create(&store.db, study, &stored, &planned).await {
        Ok(ids) => Ok(Imported {
            recordings: ids,
            blocks_ignored,
        }),
        Err(err) => {
            store.blobs.discard(&stored).await;
            Err(err.into())
        }
    }
}

//! Importing an EyeLink file into a study: parse it, find each block's video onset, turn
//! samples into per-frame gaze, and store the file and the recordings together. Shared by
//! the API, the upload page and `gazelab import`.

use serde::{Deserialize, Serialize};

use super::{AppError, AppResult};
use crate::eyelink;
use crate::gaze::frames::resolve_eye;
use crate::gaze::{EyeChoice, FrameOptions, OnsetRule, Screen, find_onset, gaze_frames};
use crate::ids::{ParticipantId, RecordingId, StudyId, VideoId};
use crate::store::blobs::Pending;
use crate::store::participants::Participant;
use crate::store::recordings::{self, NewRecording};
use crate::store::videos::{self, Video};
use crate::store::{Store, StoreError, members, participants};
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
    /// How the recordings' interest-area reports find fixations unless a report asks
    /// otherwise (default: the file's own where it has them, else I-VT).
    pub fixations: Option<crate::gaze::fixations::Detection>,
    /// How much text a `.gz` file may inflate to: the server's `--max-decompressed-bytes`,
    /// never the request's.
    #[serde(skip)]
    pub max_text_bytes: u64,
}

impl Default for ImportSettings {
    fn default() -> Self {
        ImportSettings {
            onset: OnsetRule::default(),
            eye: EyeChoice::Best,
            min_valid: 0.5,
            screen: None,
            video_rect: None,
            fixations: None,
            max_text_bytes: eyelink::DEFAULT_MAX_TEXT_BYTES,
        }
    }
}

impl ImportSettings {
    /// The settings in words, one (what, how) pair per rule, for people reading a
    /// recording's page (the API and the CSVs keep the JSON).
    pub fn describe(&self) -> Vec<(&'static str, String)> {
        let quoted: Vec<String> = self
            .onset
            .patterns
            .iter()
            .map(|p| format!("“{}”", p.trim_end()))
            .collect();
        let mut onset = format!(
            "the first message starting with {} (per-frame VFRAME messages first)",
            quoted.join(", ")
        );
        if let Some(ms) = self.onset.fallback_offset_ms {
            onset.push_str(&format!(
                "; without one, {ms} ms after the block's first sample"
            ));
        }
        let eye = match self.eye {
            EyeChoice::Best => "the eye with the smaller validation error".to_owned(),
            EyeChoice::Average => "the mean of both eyes".to_owned(),
            one => format!("the {one} eye"),
        };
        let area = |s: &Option<Screen>, otherwise: &str| {
            s.map_or_else(
                || otherwise.to_owned(),
                |s| {
                    format!(
                        "{} × {} px from ({}, {})",
                        s.right - s.left + 1.0,
                        s.bottom - s.top + 1.0,
                        s.left,
                        s.top
                    )
                },
            )
        };
        vec![
            ("Video onset", onset),
            ("Eye", eye),
            (
                "A frame has gaze",
                format!(
                    "when at least {:.0}\u{a0}% of its samples are valid",
                    self.min_valid * 100.0
                ),
            ),
            (
                "Screen",
                area(&self.screen, "as the file says (DISPLAY_COORDS)"),
            ),
            ("Video shown in", area(&self.video_rect, "the whole screen")),
            (
                "Fixations",
                self.fixations.map_or_else(
                    || "the file's own (EFIX) where it has them, else I-VT".to_owned(),
                    |d| d.describe(),
                ),
            ),
        ]
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        if !(0.0..=1.0).contains(&self.min_valid) {
            return Err(Invalid::new("min_valid", "must be a share between 0 and 1"));
        }
        if self.onset.patterns.iter().any(|p| p.trim().is_empty()) {
            return Err(Invalid::new("onset", "patterns must not be empty"));
        }
        if let Some(d) = self.fixations {
            // The same bounds a report's request is held to.
            let (threshold, duration) = match d {
                crate::gaze::fixations::Detection::File => (None, None),
                crate::gaze::fixations::Detection::Ivt {
                    velocity_deg_s,
                    min_duration_ms,
                } => (Some(velocity_deg_s), Some(min_duration_ms)),
                crate::gaze::fixations::Detection::Idt {
                    dispersion_deg,
                    min_duration_ms,
                } => (Some(dispersion_deg), Some(min_duration_ms)),
            };
            crate::gaze::fixations::Detection::parse(d.name(), threshold, duration)?;
        }
        Ok(())
    }
}

/// What an import made.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Imported {
    pub recordings: Vec<RecordingId>,
    /// Blocks of the file that were not mapped to a video (0-based).
    pub blocks_ignored: Vec<usize>,
}

/// The screen the samples are in: the settings', or the file's `DISPLAY_COORDS` or
/// `GAZE_COORDS`.
pub fn screen_of(settings: &ImportSettings, rec: &eyelink::Recording) -> Result<Screen, Invalid> {
    settings
        .screen
        .or_else(|| rec.display_coords.or(rec.gaze_coords).map(Screen::from_coords))
        .ok_or_else(|| {
            Invalid::new(
                "screen",
                "is unknown: the file has no DISPLAY_COORDS or GAZE_COORDS message; give it in the settings",
            )
        })
}

/// Parses `bytes` and plans one recording per video: the blocks that have a video onset,
/// in order, map to `videos` in order. Pure.
pub fn plan(
    bytes: &[u8],
    participant: ParticipantId,
    videos: &[Video],
    settings: &ImportSettings,
    original_name: &str,
) -> Result<(Vec<NewRecording>, Vec<usize>), AppError> {
    settings.validate()?;
    if videos.is_empty() {
        return Err(
            Invalid::new("video", "is required: name the video(s) the file recorded").into(),
        );
    }
    let rec = eyelink::parse_within(bytes, settings.max_text_bytes)?;
    let coords = screen_of(settings, &rec)?;
    // Which blocks have an onset at all; the onset itself is found below with the frame
    // rate of the video each block is mapped to (per-frame messages depend on it).
    let with_onset: Vec<usize> = rec
        .blocks
        .iter()
        .enumerate()
        .filter(|(_, b)| find_onset(b, &rec.messages, &settings.onset, videos[0].fps).is_some())
        .map(|(i, _)| i)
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
    let content_sha256 = rec.content_digest();
    let mut planned = Vec::new();
    for (index, video) in with_onset.iter().zip(videos) {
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
        let placed = gaze_frames(block, &onset, eye, &opts);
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
            format: rec.format,
            block_index: *index as i64,
            tracker: rec.tracker.clone(),
            rate_hz: block.rate_hz,
            eyes: block.eyes(),
            // `resolve_eye` leaves `best` only for a block with neither eye.
            eye_used: match eye {
                EyeChoice::Best => EyeChoice::Average,
                chosen => chosen,
            },
            onset_time: onset.time,
            onset_source: onset.source,
            block_start_time: block.start,
            settings_json: settings_json.clone(),
            content_sha256: content_sha256.clone(),
            samples: block.samples() as i64,
            missing_samples: block.missing() as i64,
            blinks: block.blinks.len() as i64,
            validation: validation.map(|v| (v.avg_deg, v.max_deg)),
            screen_width_px: opts.screen.right - opts.screen.left + 1.0,
            shown_width_px: opts.video_rect.right - opts.video_rect.left + 1.0,
            frames: placed.frames,
            gaps: placed.gaps,
        });
    }
    let used = &with_onset[..videos.len()];
    let ignored = (0..rec.blocks.len())
        .filter(|i| !used.contains(i))
        .collect();
    Ok((planned, ignored))
}

/// Whose recording an import is: a participant by id, or by code in the study of the
/// import's first video.
pub enum Who {
    Id(ParticipantId),
    Code(String),
}

/// The participant an import is for. A code is looked up in the study of the first video;
/// whether it exists in a study the caller cannot see is for the caller's membership check
/// to answer, as for any study route.
pub async fn participant(
    store: &Store,
    who: Who,
    first_video: Option<VideoId>,
) -> AppResult<Participant> {
    match who {
        Who::Id(id) => participants::get(&store.db, id)
            .await
            .map_err(AppError::not_found("participant")),
        Who::Code(code) => {
            let video = first_video.ok_or_else(|| Invalid::new("video", "is required"))?;
            let study = members::study_of_video(&store.db, video)
                .await
                .map_err(AppError::not_found("video"))?;
            participants::list(&store.db, study)
                .await?
                .into_iter()
                .find(|p| p.code == code)
                .ok_or(AppError::NotFound("participant"))
        }
    }
}

/// The study's videos by id, in the order given; another study's video is, for this study,
/// no video at all.
pub async fn study_videos(store: &Store, study: StudyId, ids: &[VideoId]) -> AppResult<Vec<Video>> {
    let mut chosen = Vec::with_capacity(ids.len());
    for &id in ids {
        match videos::get(&store.db, id).await {
            Ok(v) if v.study_id == study => chosen.push(v),
            Ok(_) => return Err(AppError::NotFound("video")),
            Err(e) => return Err(AppError::not_found("video")(e)),
        }
    }
    Ok(chosen)
}

/// An EyeLink file's text where the parser reads it: a plain file mapped where it lies; a
/// `.gz` inflated into a scratch file in `tmp/` and that mapped. No request holds an
/// inflated recording in its own memory: the map's pages are the file's, which the kernel
/// reads in and drops as it needs (three parallel reports of one recording took 3.3 GB
/// when each inflated it into memory).
pub(crate) enum Text {
    Mapped {
        map: memmap2::Mmap,
        /// The inflated text's file, removed once the map is dropped with it.
        _scratch: Option<crate::store::blobs::Scratch>,
    },
    Held(Vec<u8>),
}

impl std::ops::Deref for Text {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        match self {
            Text::Mapped { map, .. } => map,
            Text::Held(bytes) => bytes,
        }
    }
}

impl Text {
    /// The text of the file at `path` (an upload in `tmp/`, a stored file in `blobs/`),
    /// inflated to at most `max_text` bytes. Blocking: run it on a report slot's thread.
    pub(crate) fn of_file(
        blobs: &crate::store::blobs::Blobs,
        path: &std::path::Path,
        max_text: u64,
    ) -> AppResult<Text> {
        use std::io::{Read as _, Seek as _};
        let mut file = std::fs::File::open(path).map_err(StoreError::Io)?;
        let mut head = [0u8; 2];
        let n = file.read(&mut head).map_err(StoreError::Io)?;
        file.rewind().map_err(StoreError::Io)?;
        if !eyelink::is_gzip(&head[..n]) {
            return Text::mapped(file, None);
        }
        Text::inflated(blobs, std::io::BufReader::new(file), max_text)
    }

    /// The text of a file already in memory (a stored file read from a bucket).
    pub(crate) fn of_bytes(
        blobs: &crate::store::blobs::Blobs,
        bytes: Vec<u8>,
        max_text: u64,
    ) -> AppResult<Text> {
        if !eyelink::is_gzip(&bytes) {
            return Ok(Text::Held(bytes));
        }
        Text::inflated(blobs, &bytes[..], max_text)
    }

    fn inflated(
        blobs: &crate::store::blobs::Blobs,
        gz: impl std::io::Read,
        max_text: u64,
    ) -> AppResult<Text> {
        let scratch = blobs.scratch().map_err(StoreError::Io)?;
        eyelink::inflate(gz, std::io::BufWriter::new(&scratch.file), max_text)?;
        let file = scratch.file.try_clone().map_err(StoreError::Io)?;
        Text::mapped(file, Some(scratch))
    }

    fn mapped(
        file: std::fs::File,
        scratch: Option<crate::store::blobs::Scratch>,
    ) -> AppResult<Text> {
        if file.metadata().map_err(StoreError::Io)?.len() == 0 {
            // An empty file has nothing to map (and the parser says it is empty).
            return Ok(Text::Held(Vec::new()));
        }
        // SAFETY: the file is an upload's own in tmp/, a scratch file of this call's, or a
        // stored file, which is never written again once in blobs/ (a removal leaves the
        // map whole); nothing truncates any of them while the map lives.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(StoreError::Io)?;
        Ok(Text::Mapped {
            map,
            _scratch: scratch,
        })
    }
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
) -> Result<Imported, AppError> {
    let existing = recordings::from_file(&store.db, study, &file.sha256).await?;
    if !existing.is_empty() {
        return Err(AppError::Duplicate(existing));
    }
    let path = file.path().to_owned();
    let name = original_name.to_owned();
    let blobs = store.blobs.clone();
    // Mapped, not read, and a `.gz` inflated to a scratch file: the parser reads the text
    // where it lies, with no copy of it in memory; on a report slot, so that a burst of
    // imports parses one after another.
    let (planned, blocks_ignored) = super::compute::run(move || {
        let text = Text::of_file(&blobs, &path, settings.max_text_bytes)?;
        plan(&text, participant, &videos, &settings, &name)
    })
    .await??;
    // The same recording in other bytes (gzipped, CRLF line endings): found by what it holds.
    if let Some(first) = planned.first() {
        let existing = recordings::from_content(&store.db, study, &first.content_sha256).await?;
        if !existing.is_empty() {
            return Err(AppError::Duplicate(existing));
        }
    }
    let stored = store.persist(file).await?;
    match recordings::create(&store.db, study, &stored, &planned).await {
        Ok(ids) => Ok(Imported {
            recordings: ids,
            blocks_ignored,
        }),
        Err(err) => {
            store.release(&stored).await;
            Err(err.into())
        }
    }
}

/// The participant a file is for, from its name: `C07.asc`, `c07.asc.gz` or `study_C07_run1.asc`
/// all name `C07`. An exact match of the whole stem wins over a match of one of its parts.
pub fn participant_for_file<'a>(
    file_name: &str,
    participants: &'a [Participant],
) -> Option<&'a Participant> {
    let base = file_name
        .rsplit(['/', '\\'])
        .next()
        .unwrap_or(file_name)
        .to_lowercase();
    let stem = [".asc.gz", ".asc", ".gz", ".txt", ".tsv", ".xls"]
        .iter()
        .find_map(|ext| base.strip_suffix(ext))
        .unwrap_or(&base);
    participants
        .iter()
        .find(|p| p.code.to_lowercase() == stem)
        .or_else(|| {
            let parts: Vec<&str> = stem.split(|c: char| !c.is_ascii_alphanumeric()).collect();
            participants
                .iter()
                .find(|p| parts.contains(&p.code.to_lowercase().as_str()))
        })
}

/// What became of one file of a folder import.
#[derive(Debug)]
pub struct FileOutcome {
    pub path: std::path::PathBuf,
    pub result: Result<(Participant, Imported), String>,
}

/// Imports every EyeLink file among `paths` (folders are read one level deep), each for the
/// participant its name gives. One file's failure does not stop the others.
pub async fn import_paths(
    store: &Store,
    study: StudyId,
    videos: &[Video],
    settings: &ImportSettings,
    paths: &[std::path::PathBuf],
    mut progress: impl FnMut(usize, usize, &FileOutcome),
) -> Result<Vec<FileOutcome>, AppError> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let mut inside: Vec<_> = std::fs::read_dir(path)
                .map_err(StoreError::Io)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && is_eyelink_name(p))
                .collect();
            inside.sort();
            files.extend(inside);
        } else {
            files.push(path.clone());
        }
    }
    let participants = crate::store::participants::list(&store.db, study).await?;
    let mut outcomes = Vec::new();
    let total = files.len();
    for (i, path) in files.into_iter().enumerate() {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let result = match participant_for_file(&name, &participants) {
            None => Err(format!(
                "no participant of the study matches the file name '{name}'"
            )),
            Some(p) => match copy_in(store, &path).await {
                Err(e) => Err(e.to_string()),
                Ok(pending) => import(
                    store,
                    study,
                    p.id,
                    videos.to_vec(),
                    pending,
                    &name,
                    settings.clone(),
                )
                .await
                .map(|imported| (p.clone(), imported))
                .map_err(|e| match e {
                    AppError::Duplicate(ids) => format!(
                        "already imported as recording {}",
                        ids.iter()
                            .map(ToString::to_string)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    other => other.to_string(),
                }),
            },
        };
        let outcome = FileOutcome { path, result };
        progress(i + 1, total, &outcome);
        outcomes.push(outcome);
    }
    Ok(outcomes)
}

fn is_eyelink_name(path: &std::path::Path) -> bool {
    let name = path.to_string_lossy().to_lowercase();
    [".asc", ".asc.gz", ".txt", ".tsv", ".xls"]
        .iter()
        .any(|ext| name.ends_with(ext))
}

/// Copies a local file into the upload area, as an upload would arrive.
async fn copy_in(store: &Store, path: &std::path::Path) -> std::io::Result<Pending> {
    use tokio::io::AsyncReadExt;
    let mut file = tokio::fs::File::open(path).await?;
    let mut writer = store.blobs.writer().await?;
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf).await?;
        if n == 0 {
            break;
        }
        writer.write(&buf[..n]).await?;
    }
    writer.finish().await
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::{Group, Sex};

    fn p(id: i64, code: &str) -> Participant {
        Participant {
            id: ParticipantId(id),
            study_id: StudyId(1),
            code: code.into(),
            group: Group::Child,
            age_years: None,
            sex: Sex::Unknown,
            notes: String::new(),
            created_at: 0,
        }
    }

    #[test]
    fn file_names_name_their_participant() {
        let ps = [p(1, "C07"), p(2, "C070"), p(3, "A01")];
        assert_eq!(
            participant_for_file("C07.asc", &ps).unwrap().id,
            ParticipantId(1)
        );
        assert_eq!(
            participant_for_file("c070.asc.gz", &ps).unwrap().id,
            ParticipantId(2)
        );
        assert_eq!(
            participant_for_file("/data/gaze_A01_run1.asc", &ps)
                .unwrap()
                .id,
            ParticipantId(3)
        );
        assert!(participant_for_file("B99.asc", &ps).is_none());
    }

    #[test]
    fn settings_are_checked() {
        let bad = ImportSettings {
            min_valid: 1.5,
            ..ImportSettings::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "min_valid");
    }
}

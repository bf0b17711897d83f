//! Interest-area reports of stored recordings: each recording's EyeLink file is read again
//! (the stored blob), its block's fixations taken from the file or detected, put on the
//! video's clock with the recording's own onset and screen, and tested against the scene's
//! regions under the study's rule (`gaze::areas`). Computed on every request, so a report
//! always follows the current scene and rule and names both.

use super::labels::{VideoScene, margin_px, recordings_with_scenes, video_scene};
use super::{AppError, AppResult};
use crate::eyelink::{self, Block, Event, Eye, EyeTrack};
use crate::gaze::EyeChoice;
use crate::gaze::areas::{self, AreaRow, PeriodRule, VideoFixation};
use crate::gaze::fixations::{self, Detection, Geometry};
use crate::gaze::labels::LabelRule;
use crate::ids::{RecordingId, StudyId, VideoId};
use crate::store::recordings::{self, Recording};
use crate::store::{Store, labels as rules};

/// What a report is asked for: how fixations are found (none: the file's own where it has
/// them, else I-VT) and which part of the video counts.
#[derive(Debug, Clone, Copy)]
pub struct Ask {
    pub detection: Option<Detection>,
    pub period: PeriodRule,
}

/// One recording's fixations on the video's clock, and how they were found.
pub struct Fixations {
    pub detection: Detection,
    pub fixations: Vec<VideoFixation>,
}

/// One recording's report.
pub struct RecordingReport {
    pub recording: Recording,
    pub detection: Detection,
    pub fixations: usize,
    pub rows: Vec<AreaRow>,
}

/// A study's report, with what produced it.
pub struct Report {
    pub rule: LabelRule,
    pub period: PeriodRule,
    /// (video, scene version) of each video reported on.
    pub scenes: Vec<(VideoId, i64)>,
    pub recordings: Vec<RecordingReport>,
}

/// The eye a recording's frames were made from, and the file's fixation events of it.
fn eye_of(block: &Block, used: EyeChoice) -> (EyeTrack, Vec<&Event>) {
    let events =
        |eye: Eye| -> Vec<&Event> { block.fixations.iter().filter(|e| e.eye == eye).collect() };
    match (used, &block.left, &block.right) {
        (EyeChoice::Left, Some(l), _) => (l.clone(), events(Eye::Left)),
        (EyeChoice::Right, _, Some(r)) => (r.clone(), events(Eye::Right)),
        (_, Some(l), Some(r)) => {
            // Both eyes averaged where both have a position, either alone elsewhere; the
            // tracker's events are per eye, so those of the right eye stand for them.
            let n = l.x.len();
            let mut avg = EyeTrack {
                x: vec![f32::NAN; n],
                y: vec![f32::NAN; n],
                pupil: vec![0.0; n],
            };
            for i in 0..n {
                let (a, b) = (l.valid(i), r.valid(i));
                let (x, y, p) = match (a, b) {
                    (true, true) => ((l.x[i] + r.x[i]) / 2.0, (l.y[i] + r.y[i]) / 2.0, 1.0),
                    (true, false) => (l.x[i], l.y[i], 1.0),
                    (false, true) => (r.x[i], r.y[i], 1.0),
                    (false, false) => continue,
                };
                (avg.x[i], avg.y[i], avg.pupil[i]) = (x, y, p);
            }
            (avg, events(Eye::Right))
        }
        (_, Some(l), None) => (l.clone(), events(Eye::Left)),
        (_, None, Some(r)) => (r.clone(), events(Eye::Right)),
        (_, None, None) => (EyeTrack::default(), Vec::new()),
    }
}

/// A recording's fixations on its video's clock, found by `detection` (none: the file's
/// own where the block has them, else I-VT with its defaults).
async fn recording_fixations(
    store: &Store,
    r: &Recording,
    vs: &VideoScene,
    rule: &LabelRule,
    detection: Option<Detection>,
) -> AppResult<Fixations> {
    let unreadable = |e: std::io::Error| {
        AppError::internal(format!("the recording's file does not read back: {e}"))
    };
    // From a bucket the (compressed) file comes into memory; from the folder it is read
    // where it lies.
    let held = match store.blobs.bucket() {
        Some(_) => Some(store.blobs.read(&r.sha256).await.map_err(unreadable)?),
        None => None,
    };
    let path = store.blobs.path_of(&r.sha256).map_err(unreadable)?;
    let blobs = store.blobs.clone();
    let (r, video, rule) = (r.clone(), vs.video.clone(), *rule);
    // A report slot bounds how many recordings are parsed at once; the text is mapped (a
    // `.gz` inflated to a scratch file first), never held in memory. A stored file was
    // within the ceiling when it was imported.
    super::compute::run(move || -> AppResult<Fixations> {
        let max = eyelink::DEFAULT_MAX_TEXT_BYTES;
        let text = match held {
            Some(bytes) => super::import::Text::of_bytes(&blobs, bytes, max)?,
            None => super::import::Text::of_file(&blobs, &path, max)?,
        };
        let rec = eyelink::parse_within(&text, max)?;
        let block = rec
            .blocks
            .get(r.block_index as usize)
            .ok_or_else(|| AppError::internal("the recording's block is not in its file"))?;
        let settings: super::import::ImportSettings =
            serde_json::from_str(&r.settings_json).unwrap_or_default();
        let screen = super::import::screen_of(&settings, &rec)?;
        let shown = settings.video_rect.unwrap_or(screen);
        let (eye, events) = eye_of(block, r.eye_used);
        let events: Vec<Event> = events.into_iter().copied().collect();
        // The report's request, else the import's setting, else the file's own events
        // where there are any.
        let detection = detection
            .or(settings.fixations)
            .unwrap_or(if events.is_empty() {
                Detection::IVT
            } else {
                Detection::File
            });
        let geometry = Geometry {
            width_px: screen.right - screen.left + 1.0,
            height_px: screen.bottom - screen.top + 1.0,
            width_mm: rule.screen_width_mm,
            distance_mm: rule.viewing_distance_mm,
        };
        let period_ms = 1000.0 / block.rate_hz;
        let found = fixations::fixations(
            detection,
            &block.time,
            &eye,
            &events,
            &geometry,
            block.rate_hz,
        );
        let fixations = found
            .iter()
            .map(|f| VideoFixation {
                onset_ms: f.onset_ms - r.onset_time,
                // The time the fixation's samples cover, as EyeLink states a duration.
                duration_ms: f.duration_ms() + period_ms,
                samples: (f.first..=f.last)
                    .filter(|&i| eye.valid(i) && block.time[i] >= r.onset_time)
                    .map(|i| {
                        let t = block.time[i] - r.onset_time;
                        let (x, y) = shown.to_video(
                            f64::from(eye.x[i]),
                            f64::from(eye.y[i]),
                            video.width as f64,
                            video.height as f64,
                        );
                        ((t * video.fps / 1000.0).floor() as usize, x, y)
                    })
                    .collect(),
            })
            .collect();
        Ok(Fixations {
            detection,
            fixations,
        })
    })
    .await?
}

/// The report of every recording of the study (or of one video of it).
pub async fn study_report(
    store: &Store,
    study: StudyId,
    only: Option<VideoId>,
    ask: Ask,
) -> AppResult<Report> {
    let rule = rules::rule(&store.db, study).await?;
    let (list, scenes) = recordings_with_scenes(store, study, only).await?;
    let mut out = Vec::new();
    for r in list {
        let vs = &scenes[&r.video_id];
        out.push(recording_report(store, r, vs, &rule, ask).await?);
    }
    let mut versions: Vec<(VideoId, i64)> =
        scenes.iter().map(|(id, vs)| (*id, vs.version)).collect();
    versions.sort();
    Ok(Report {
        rule,
        period: ask.period,
        scenes: versions,
        recordings: out,
    })
}

async fn recording_report(
    store: &Store,
    r: Recording,
    vs: &VideoScene,
    rule: &LabelRule,
    ask: Ask,
) -> AppResult<RecordingReport> {
    let found = recording_fixations(store, &r, vs, rule, ask.detection).await?;
    let period = ask.period.period(&vs.scene, vs.regions.len(), vs.video.fps);
    let margin = margin_px(rule, &r, &vs.video) as f32;
    let rows = areas::report(&found.fixations, &vs.regions, margin, vs.video.fps, &period);
    Ok(RecordingReport {
        recording: r,
        detection: found.detection,
        fixations: found.fixations.len(),
        rows,
    })
}

/// One recording's fixations for its scanpath, when the recording is of `study` (and of
/// `video`, when one is named): checked before its file is read.
pub async fn scanpath(
    store: &Store,
    id: RecordingId,
    study: StudyId,
    video: Option<VideoId>,
    detection: Option<Detection>,
) -> AppResult<(Recording, Fixations)> {
    let r = recordings::get(&store.db, id)
        .await
        .map_err(AppError::not_found("recording"))?;
    if r.study_id != study || video.is_some_and(|v| v != r.video_id) {
        // Another study's recording, or another video's, is none of the asker's.
        return Err(AppError::NotFound("recording"));
    }
    let rule = rules::rule(&store.db, r.study_id).await?;
    let vs = video_scene(store, r.video_id).await?;
    let found = recording_fixations(store, &r, &vs, &rule, detection).await?;
    Ok((r, found))
}

/// One group's figures for an area: means over the group's recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupFigures {
    pub group: crate::study::Group,
    pub recordings: usize,
    pub dwell_ms: f64,
    /// Mean of the recordings' dwell % of the area's time on screen (those where it was).
    pub dwell_pct_visible: Option<f64>,
    pub fixations: f64,
    /// Mean first fixation time of the recordings that fixated the area.
    pub first_fixation_ms: Option<f64>,
    pub fixated: usize,
    pub skipped: usize,
}

/// An area's figures per group, for the report's page.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaSummary {
    pub area: areas::Area,
    pub groups: Vec<GroupFigures>,
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The report's areas with their group means, children first.
pub fn summary(report: &Report) -> Vec<AreaSummary> {
    areas::Area::all()
        .into_iter()
        .enumerate()
        .map(|(i, area)| AreaSummary {
            area,
            groups: crate::study::Group::ALL
                .iter()
                .filter_map(|&group| {
                    let rows: Vec<&AreaRow> = report
                        .recordings
                        .iter()
                        .filter(|r| r.recording.participant_group == group)
                        .map(|r| &r.rows[i])
                        .collect();
                    (!rows.is_empty()).then(|| GroupFigures {
                        group,
                        recordings: rows.len(),
                        dwell_ms: mean(rows.iter().map(|r| r.dwell_ms)).unwrap_or(0.0),
                        dwell_pct_visible: mean(rows.iter().filter_map(|r| r.dwell_pct_visible)),
                        fixations: mean(rows.iter().map(|r| r.fixations as f64)).unwrap_or(0.0),
                        first_fixation_ms: mean(rows.iter().filter_map(|r| r.first_fixation_ms)),
                        fixated: rows.iter().filter(|r| r.fixations > 0).count(),
                        skipped: rows.iter().filter(|r| r.skipped).count(),
                    })
                })
                .collect(),
        })
        .collect()
}

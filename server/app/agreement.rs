//! Agreement between two annotations of a video's scene (two kept versions of it, by one
//! annotator and another, say): per slot and person, under the study's labelling geometry.

use serde::Serialize;

use super::{AppError, AppResult};
use crate::gaze::labels::{self, Label, LabelRule, LabelSet};
use crate::gaze::metrics::metrics;
use crate::ids::{RecordingId, VideoId};
use crate::scene::agreement::{self, SceneAgreement};
use crate::scene::regions;
use crate::store::{Store, labels as rules, recordings, scenes, videos};
use crate::study::Group;

/// One recording's gaze labels under both annotations: the downstream cost of the
/// annotator's choice.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct LabelDifference {
    pub recording_id: RecordingId,
    pub participant: String,
    pub group: Group,
    /// Frames with gaze.
    pub frames: usize,
    /// Of those, the share whose label differs between the two annotations (L5, L13).
    pub differ_l5: f64,
    pub differ_l13: f64,
    /// The paper's metrics (L5) under the first annotation and the second.
    pub max_label_frame: [usize; 2],
    pub total_label_shifts: [usize; 2],
    pub mean_label_frame: [f64; 2],
}

/// Two annotations compared, and what the choice between them changes downstream.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct VersionAgreement {
    pub a: i64,
    pub b: i64,
    /// Degrees of visual angle per video pixel the degrees assume.
    pub degrees_per_pixel: f64,
    pub scene: SceneAgreement,
    /// Over every recording's frames with gaze: the share whose label differs.
    pub differ_l5: Option<f64>,
    pub differ_l13: Option<f64>,
    pub recordings: Vec<LabelDifference>,
}

/// A recording's labels under each annotation compared, with its metrics under each.
fn difference(
    r: &recordings::Recording,
    frames: &[crate::gaze::GazeFrame],
    under: [&[[Option<crate::scene::Rect>; crate::scene::REGIONS]]; 2],
    margin: f32,
    split_after: Option<f64>,
) -> LabelDifference {
    let [la, lb] = under.map(|regions| labels::labels(frames, regions, margin));
    let seen: Vec<usize> = (0..la.len()).filter(|&k| la[k] != Label::Missing).collect();
    let (ia, ib) = (
        labels::indices(&la, LabelSet::L5),
        labels::indices(&lb, LabelSet::L5),
    );
    let n = seen.len().max(1) as f64;
    let [ma, mb] = [&ia, &ib].map(|i| metrics(i, LabelSet::L5.count(), split_after));
    LabelDifference {
        recording_id: r.id,
        participant: r.participant_code.clone(),
        group: r.participant_group,
        frames: seen.len(),
        differ_l5: seen.iter().filter(|&&k| ia[k] != ib[k]).count() as f64 / n,
        differ_l13: seen.iter().filter(|&&k| la[k] != lb[k]).count() as f64 / n,
        max_label_frame: [ma.max_label_frame, mb.max_label_frame],
        total_label_shifts: [ma.total_label_shifts, mb.total_label_shifts],
        mean_label_frame: [ma.mean_label_frame, mb.mean_label_frame],
    }
}

/// Degrees of visual angle per video pixel for a video shown across the whole width of the
/// rule's screen (the labelling rule's set-up; a recording shown smaller has more).
pub fn degrees_per_pixel(rule: &LabelRule, video_width: f64) -> f64 {
    let half = (rule.screen_width_mm / 2.0).atan2(rule.viewing_distance_mm);
    2.0 * half.to_degrees() / video_width
}

/// Versions `a` and `b` of a video's scene compared, and every recording of the video
/// labelled under each.
pub async fn versions(
    store: &Store,
    video: VideoId,
    a: i64,
    b: i64,
) -> AppResult<VersionAgreement> {
    let v = videos::get(&store.db, video)
        .await
        .map_err(AppError::not_found("video"))?;
    let rule = rules::rule(&store.db, v.study_id).await?;
    let first = scenes::version(&store.db, video, a)
        .await
        .map_err(AppError::not_found("scene version"))?;
    let second = scenes::version(&store.db, video, b)
        .await
        .map_err(AppError::not_found("scene version"))?;
    let per_px = degrees_per_pixel(&rule, v.width as f64);
    let frames = v.frame_count as u32;
    let scene = agreement::compare(&first, &second, frames, Some(per_px));
    let (ra, rb) = (regions(&first, frames), regions(&second, frames));
    let mut out = Vec::new();
    for r in recordings::list(&store.db, v.study_id).await? {
        if r.video_id != video {
            continue;
        }
        let gaze = recordings::frames(&store.db, r.id).await?;
        let margin = super::labels::margin_px(&rule, &r, &v) as f32;
        out.push(difference(
            &r,
            &gaze,
            [&ra, &rb],
            margin,
            rule.split_after_frames(v.fps),
        ));
    }
    let total: usize = out.iter().map(|d| d.frames).sum();
    let pooled = |f: fn(&LabelDifference) -> f64| {
        (total > 0).then(|| out.iter().map(|d| f(d) * d.frames as f64).sum::<f64>() / total as f64)
    };
    Ok(VersionAgreement {
        a,
        b,
        degrees_per_pixel: per_px,
        differ_l5: pooled(|d| d.differ_l5),
        differ_l13: pooled(|d| d.differ_l13),
        scene,
        recordings: out,
    })
}

/// Three or more kept versions of a video's scene compared (Fleiss' κ, Krippendorff's α).
pub async fn many_versions(
    store: &Store,
    video: VideoId,
    versions: &[i64],
) -> AppResult<agreement::ManyAgreement> {
    if !(3..=20).contains(&versions.len()) {
        return Err(crate::study::Invalid::new(
            "versions",
            "name 3 to 20 versions (two: use a and b)",
        )
        .into());
    }
    let v = videos::get(&store.db, video)
        .await
        .map_err(AppError::not_found("video"))?;
    let mut docs = Vec::with_capacity(versions.len());
    for &n in versions {
        docs.push(
            scenes::version(&store.db, video, n)
                .await
                .map_err(AppError::not_found("scene version"))?,
        );
    }
    Ok(agreement::compare_many(&docs, v.frame_count as u32))
}

//! Agreement between two annotations of a video's scene (two kept versions of it, by one
//! annotator and another, say): per slot and person, under the study's labelling geometry.

use super::{AppError, AppResult};
use crate::gaze::labels::LabelRule;
use crate::ids::VideoId;
use crate::scene::agreement::{self, SceneAgreement};
use crate::store::{Store, labels as rules, scenes, videos};

/// Degrees of visual angle per video pixel for a video shown across the whole width of the
/// rule's screen (the labelling rule's set-up; a recording shown smaller has more).
pub fn degrees_per_pixel(rule: &LabelRule, video_width: f64) -> f64 {
    let half = (rule.screen_width_mm / 2.0).atan2(rule.viewing_distance_mm);
    2.0 * half.to_degrees() / video_width
}

/// Versions `a` and `b` of a video's scene compared.
pub async fn versions(store: &Store, video: VideoId, a: i64, b: i64) -> AppResult<SceneAgreement> {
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
    Ok(agreement::compare(
        &first,
        &second,
        v.frame_count as u32,
        Some(degrees_per_pixel(&rule, v.width as f64)),
    ))
}

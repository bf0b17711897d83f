//! Agreement between two annotations of a video's scene (two kept versions of it, by one
//! annotator and another, say): per slot and person, under the study's labelling geometry.

use serde::Serialize;

use super::{AppError, AppResult};
use crate::gaze::labels::{self, Label, LabelRule, LabelSet};
use crate::gaze::metrics::metrics;
use crate::ids::{AnnotationId, RecordingId, VideoId};
use crate::scene::Scene;
use crate::scene::agreement::{self, SceneAgreement};
use crate::scene::regions;
use crate::store::annotations::{self, Annotation};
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

/// One of the two scenes compared: an annotation's version.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Side {
    pub annotation_id: AnnotationId,
    /// Whose annotation it is (none once the account is gone).
    pub annotator: Option<String>,
    pub version: i64,
    /// Whether it is the video's reference (the one labels use).
    pub is_reference: bool,
}

/// Two annotations compared, and what the choice between them changes downstream.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct VersionAgreement {
    /// The versions compared (`first` and `second` say whose).
    pub a: i64,
    pub b: i64,
    pub first: Side,
    pub second: Side,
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

fn side(a: &Annotation, version: i64) -> Side {
    Side {
        annotation_id: a.id,
        annotator: a.owner.clone(),
        version,
        is_reference: a.is_reference,
    }
}

/// A kept version's scene and the side it is.
async fn kept(store: &Store, video: VideoId, version: i64) -> AppResult<(Side, Scene)> {
    let (id, scene) = scenes::version(&store.db, video, version)
        .await
        .map_err(AppError::not_found("scene version"))?;
    let a = annotations::get(&store.db, id).await?;
    Ok((side(&a, version), scene))
}

/// An annotation of the video's current scene and the side it is.
async fn current(store: &Store, video: VideoId, id: AnnotationId) -> AppResult<(Side, Scene)> {
    let a = annotations::get(&store.db, id)
        .await
        .map_err(AppError::not_found("annotation"))?;
    if a.video_id != video {
        return Err(AppError::NotFound("annotation"));
    }
    let (version, scene) = scenes::of_annotation(&store.db, id).await?;
    Ok((side(&a, version), scene))
}

/// Versions `a` and `b` of a video's scene compared, and every recording of the video
/// labelled under each.
pub async fn versions(
    store: &Store,
    video: VideoId,
    a: i64,
    b: i64,
) -> AppResult<VersionAgreement> {
    let first = kept(store, video, a).await?;
    let second = kept(store, video, b).await?;
    compare(store, video, first, second).await
}

/// Two annotations of a video as they are now compared, and every recording of the video
/// labelled under each.
pub async fn annotations(
    store: &Store,
    video: VideoId,
    a: AnnotationId,
    b: AnnotationId,
) -> AppResult<VersionAgreement> {
    let first = current(store, video, a).await?;
    let second = current(store, video, b).await?;
    compare(store, video, first, second).await
}

async fn compare(
    store: &Store,
    video: VideoId,
    (sa, first): (Side, Scene),
    (sb, second): (Side, Scene),
) -> AppResult<VersionAgreement> {
    let v = videos::get(&store.db, video)
        .await
        .map_err(AppError::not_found("video"))?;
    let rule = rules::rule(&store.db, v.study_id).await?;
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
        a: sa.version,
        b: sb.version,
        first: sa,
        second: sb,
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
    let versions = distinct(versions);
    check_many(versions.len(), "versions")?;
    let mut docs = Vec::with_capacity(versions.len());
    for n in versions {
        docs.push(kept(store, video, n).await?.1);
    }
    many(store, video, docs).await
}

/// Three or more annotations of a video as they are now compared.
pub async fn many_annotations(
    store: &Store,
    video: VideoId,
    ids: &[AnnotationId],
) -> AppResult<agreement::ManyAgreement> {
    let ids = distinct(ids);
    check_many(ids.len(), "annotations")?;
    let mut docs = Vec::with_capacity(ids.len());
    for id in ids {
        docs.push(current(store, video, id).await?.1);
    }
    many(store, video, docs).await
}

/// Each of `named` once, in the order first named: an annotation named twice is one
/// annotator, not two who agree perfectly.
fn distinct<T: Copy + Eq + std::hash::Hash>(named: &[T]) -> Vec<T> {
    let mut seen = std::collections::HashSet::new();
    named.iter().copied().filter(|x| seen.insert(*x)).collect()
}

fn check_many(n: usize, field: &'static str) -> AppResult<()> {
    if !(3..=20).contains(&n) {
        return Err(crate::study::Invalid::new(
            field,
            "name 3 to 20 different ones (two: use a and b)",
        )
        .into());
    }
    Ok(())
}

async fn many(
    store: &Store,
    video: VideoId,
    docs: Vec<Scene>,
) -> AppResult<agreement::ManyAgreement> {
    let v = videos::get(&store.db, video)
        .await
        .map_err(AppError::not_found("video"))?;
    let frames = v.frame_count as u32;
    super::compute::run(move || agreement::compare_many(&docs, frames)).await
}

/// The comparison as a long table (section, name, measure, value): one row per figure,
/// so that R or pandas read it without knowing its shape.
pub fn csv(r: &VersionAgreement) -> Vec<u8> {
    let mut sheet = crate::sheet::Sheet::default();
    let mut row = |section: &str, name: &str, measure: &str, value: String| {
        sheet.row([section, name, measure, value.as_str()]);
    };
    row("section", "name", "measure", "value".into());
    let num = |v: Option<f64>| v.map_or_else(String::new, |v| v.to_string());
    for (label, s) in [("first", &r.first), ("second", &r.second)] {
        row(
            "scenes",
            label,
            "annotation_id",
            s.annotation_id.to_string(),
        );
        row(
            "scenes",
            label,
            "annotator",
            s.annotator.clone().unwrap_or_default(),
        );
        row("scenes", label, "version", s.version.to_string());
    }
    row("downstream", "all", "differ_l5", num(r.differ_l5));
    row("downstream", "all", "differ_l13", num(r.differ_l13));
    for s in &r.scene.slots {
        let n = s.slot.as_str();
        for (m, v) in [
            ("both", s.both as f64),
            ("either", s.either as f64),
            ("neither", s.neither as f64),
        ] {
            row("slot", n, m, v.to_string());
        }
        for (m, v) in [
            ("presence_kappa", s.presence_kappa),
            ("iou_mean", s.iou_mean),
            ("iou_median", s.iou_median),
            ("iou_at_least_50", s.iou_at_least_50),
            ("iou_at_least_75", s.iou_at_least_75),
            ("centre_px_mean", s.centre_px_mean),
            ("centre_deg_mean", s.centre_deg_mean),
        ] {
            row("slot", n, m, num(v));
        }
    }
    for p in &r.scene.persons {
        let n = format!("person{}", p.person);
        row("person", &n, "frames", p.frames.to_string());
        for (m, v) in [
            ("waving_kappa", p.waving_kappa),
            ("pointing_kappa", p.pointing_kappa),
            ("speaking_kappa", p.speaking_kappa),
            ("distance_mean_abs_m", p.distance_mean_abs_m),
            ("distance_icc", p.distance_icc),
            ("angle_mean_abs_deg", p.angle_mean_abs_deg),
            ("angle_icc", p.angle_icc),
        ] {
            row("person", &n, m, num(v));
        }
    }
    for d in &r.recordings {
        let n = format!("{} ({})", d.participant, d.recording_id);
        row("recording", &n, "frames", d.frames.to_string());
        row("recording", &n, "differ_l5", d.differ_l5.to_string());
        row("recording", &n, "differ_l13", d.differ_l13.to_string());
        for (k, under) in ["first", "second"].iter().enumerate() {
            row(
                "recording",
                &n,
                &format!("max_label_frame_{under}"),
                d.max_label_frame[k].to_string(),
            );
            row(
                "recording",
                &n,
                &format!("total_label_shifts_{under}"),
                d.total_label_shifts[k].to_string(),
            );
            row(
                "recording",
                &n,
                &format!("mean_label_frame_{under}"),
                d.mean_label_frame[k].to_string(),
            );
        }
    }
    sheet.finish()
}

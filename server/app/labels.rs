//! Gaze labels of stored recordings: loads the reference scene's current version and the study's
//! current rule and labels every frame with the pure `gaze::labels`, on every request; each
//! answer names both, so a result is never silently stale.

use std::collections::HashMap;

use crate::gaze::labels::{self, Label, LabelRule};
use crate::ids::{AnnotationId, RecordingId, StudyId, VideoId};
use crate::scene::{REGIONS, Rect, regions};
use crate::store::recordings::{self, Recording};
use crate::store::videos::{self, Video};
use crate::store::{Store, StoreError, labels as rules, scenes};
use crate::study::Group;

type Regions = Vec<[Option<Rect>; REGIONS]>;

/// A video's dense regions under its current scene.
pub(super) struct VideoScene {
    pub video: Video,
    /// The reference annotation the scene is (none for a video never annotated).
    pub annotation: Option<AnnotationId>,
    pub version: i64,
    pub scene: crate::scene::Scene,
    pub regions: Regions,
}

pub(super) async fn video_scene(store: &Store, id: VideoId) -> Result<VideoScene, StoreError> {
    let video = videos::get(&store.db, id).await?;
    let (annotation, version, scene) = scenes::reference(&store.db, id).await?;
    let regions = regions(&scene, video.frame_count as u32);
    Ok(VideoScene {
        video,
        annotation,
        version,
        scene,
        regions,
    })
}

/// The study's recordings (of one video, when `only` names one) and their videos' scenes,
/// each scene loaded once.
pub(super) async fn recordings_with_scenes(
    store: &Store,
    study: StudyId,
    only: Option<VideoId>,
) -> Result<(Vec<Recording>, HashMap<VideoId, VideoScene>), StoreError> {
    let mut scenes: HashMap<VideoId, VideoScene> = HashMap::new();
    let mut out = Vec::new();
    for r in recordings::list(&store.db, study).await? {
        if only.is_some_and(|v| v != r.video_id) {
            continue;
        }
        if let std::collections::hash_map::Entry::Vacant(e) = scenes.entry(r.video_id) {
            e.insert(video_scene(store, r.video_id).await?);
        }
        out.push(r);
    }
    Ok((out, scenes))
}

pub(super) fn margin_px(rule: &LabelRule, r: &Recording, video: &Video) -> f64 {
    let width = video.width as f64;
    rule.margin_video_px(
        r.screen_width_px.unwrap_or(width),
        r.shown_width_px.unwrap_or(width),
        width,
    )
}

/// A recording's labels and what produced them.
pub struct RecordingLabels {
    pub recording: Recording,
    pub video: Video,
    pub rule: LabelRule,
    /// The margin in video pixels for this recording.
    pub margin_px: f64,
    pub annotation_id: Option<AnnotationId>,
    pub scene_version: i64,
    pub labels: Vec<Label>,
    pub frames: Vec<crate::gaze::GazeFrame>,
}

pub async fn recording_labels(
    store: &Store,
    id: RecordingId,
) -> Result<RecordingLabels, StoreError> {
    let recording = recordings::get(&store.db, id).await?;
    let vs = video_scene(store, recording.video_id).await?;
    let rule = rules::rule(&store.db, recording.study_id).await?;
    let frames = recordings::frames(&store.db, id).await?;
    let margin = margin_px(&rule, &recording, &vs.video);
    let labels = labels::labels(&frames, &vs.regions, margin as f32);
    Ok(RecordingLabels {
        recording,
        video: vs.video,
        rule,
        margin_px: margin,
        annotation_id: vs.annotation,
        scene_version: vs.version,
        labels,
        frames,
    })
}

/// A stored recording with its labels.
pub struct Labelled {
    pub recording: Recording,
    pub video: Video,
    pub annotation_id: Option<AnnotationId>,
    pub scene_version: i64,
    pub labels: Vec<Label>,
}

/// The labels of every recording of the study (or of one of its videos), under the
/// study's rule.
pub async fn study_labels(
    store: &Store,
    study: StudyId,
    only: Option<VideoId>,
) -> Result<(LabelRule, Vec<Labelled>), StoreError> {
    let rule = rules::rule(&store.db, study).await?;
    let (list, scenes) = recordings_with_scenes(store, study, only).await?;
    let mut out = Vec::new();
    for r in list {
        let vs = &scenes[&r.video_id];
        let frames = recordings::frames(&store.db, r.id).await?;
        let margin = margin_px(&rule, &r, &vs.video);
        out.push(Labelled {
            labels: labels::labels(&frames, &vs.regions, margin as f32),
            video: vs.video.clone(),
            annotation_id: vs.annotation,
            scene_version: vs.version,
            recording: r,
        });
    }
    Ok((rule, out))
}

/// A labelled recording's participant group.
pub(super) fn group_of(l: &Labelled) -> Group {
    l.recording.participant_group
}

/// Whether the dataset takes this labelled recording.
pub(super) fn taken(spec: &crate::learn::DatasetSpec, l: &Labelled) -> bool {
    spec.takes(
        group_of(l),
        &l.recording.participant_code,
        l.video.id,
        l.video.kind,
    )
}

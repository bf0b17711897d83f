//! Gaze metrics of every recording of a study under a label set (`gaze::metrics` over the
//! labels of `labels`).

use serde::Serialize;

use super::labels::study_labels;
use crate::gaze::labels::{self, LabelRule, LabelSet};
use crate::gaze::metrics::{Metrics, metrics};
use crate::ids::{ParticipantId, RecordingId, StudyId, VideoId};
use crate::store::{Store, StoreError};
use crate::study::{Group, VideoKind};

/// One participant × video's metrics.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct MetricsRow {
    pub recording_id: RecordingId,
    pub participant_id: ParticipantId,
    pub participant_code: String,
    pub group: Group,
    pub video_id: VideoId,
    pub video_title: String,
    pub video_kind: VideoKind,
    /// The video's frame rate: the metrics count frames, and frames / fps are seconds.
    pub video_fps: f64,
    /// The annotation (the video's reference) and version whose regions labelled it.
    pub annotation_id: Option<crate::ids::AnnotationId>,
    pub scene_version: i64,
    #[serde(flatten)]
    pub metrics: Metrics,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct StudyMetrics {
    pub set: LabelSet,
    pub labels: Vec<String>,
    pub rule: LabelRule,
    pub rows: Vec<MetricsRow>,
}

/// Metrics of every recording of the study under `set`.
pub async fn study_metrics(
    store: &Store,
    study: StudyId,
    set: LabelSet,
) -> Result<StudyMetrics, StoreError> {
    let (rule, labelled) = study_labels(store, study, None).await?;
    let rows = labelled
        .into_iter()
        .map(|l| MetricsRow {
            recording_id: l.recording.id,
            participant_id: l.recording.participant_id,
            participant_code: l.recording.participant_code,
            group: l.recording.participant_group,
            video_id: l.video.id,
            video_title: l.video.title,
            video_kind: l.video.kind,
            video_fps: l.video.fps,
            annotation_id: l.annotation_id,
            scene_version: l.scene_version,
            metrics: metrics(
                &labels::indices(&l.labels, set),
                set.count(),
                rule.split_after_frames(l.video.fps),
            ),
        })
        .collect();
    Ok(StudyMetrics {
        set,
        labels: set.names(),
        rule,
        rows,
    })
}

//! Training sets (docs/ARCHITECTURE.md, "Training sets"): windows of 30 consecutive frames of scene
//! features, the target being the label of the frame right after the window; a window
//! whose target is missing or `none` is dropped. One sample per (participant, window). Pure.

use serde::{Deserialize, Serialize};

use crate::gaze::labels::LabelSet;
use crate::ids::VideoId;
use crate::scene::FEATURES;
use crate::study::{Group, Invalid, VideoKind};

pub const WINDOW: usize = 30;

/// A saved filter over a study's recordings, and how to cut them into windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetSpec {
    /// Participant groups to take (empty: both).
    pub groups: Vec<Group>,
    /// Videos to take (empty: all, subject to `video_kinds`).
    pub video_ids: Vec<VideoId>,
    pub video_kinds: Vec<VideoKind>,
    /// Participant codes to take (empty: all).
    pub participants: Vec<String>,
    pub set: LabelSet,
    /// Frames between the starts of two windows (1 in the paper).
    pub step: usize,
}

impl Default for DatasetSpec {
    fn default() -> Self {
        DatasetSpec {
            groups: Vec::new(),
            video_ids: Vec::new(),
            video_kinds: Vec::new(),
            participants: Vec::new(),
            set: LabelSet::L5,
            step: 1,
        }
    }
}

impl DatasetSpec {
    pub fn validate(&self) -> Result<(), Invalid> {
        if !(1..=300).contains(&self.step) {
            return Err(Invalid::new("step", "must be 1 to 300 frames"));
        }
        Ok(())
    }

    /// Whether the set takes recordings of this video.
    pub fn takes_video(&self, video: VideoId, kind: VideoKind) -> bool {
        (self.video_ids.is_empty() || self.video_ids.contains(&video))
            && (self.video_kinds.is_empty() || self.video_kinds.contains(&kind))
    }

    /// Whether a recording of this participant and video is in the set.
    pub fn takes(&self, group: Group, code: &str, video: VideoId, kind: VideoKind) -> bool {
        (self.groups.is_empty() || self.groups.contains(&group))
            && self.takes_video(video, kind)
            && (self.participants.is_empty() || self.participants.iter().any(|p| p == code))
    }

    /// The paper's eight configurations: each group on each video kind, both groups per
    /// kind, both kinds per group.
    pub fn paper(set: LabelSet) -> Vec<(String, DatasetSpec)> {
        let kinds = [
            (VideoKind::Animation, "animation"),
            (VideoKind::LiveAction, "live action"),
        ];
        let groups = [(Group::Child, "children"), (Group::Adult, "adults")];
        let spec = |groups: Vec<Group>, kinds: Vec<VideoKind>| DatasetSpec {
            groups,
            video_kinds: kinds,
            set,
            ..DatasetSpec::default()
        };
        let mut out = Vec::new();
        for (g, gn) in groups {
            for (k, kn) in kinds {
                out.push((format!("{gn}, {kn} ({set:?})"), spec(vec![g], vec![k])));
            }
        }
        for (k, kn) in kinds {
            out.push((
                format!("both groups, {kn} ({set:?})"),
                spec(vec![], vec![k]),
            ));
        }
        for (g, gn) in groups {
            out.push((
                format!("{gn}, both videos ({set:?})"),
                spec(vec![g], vec![]),
            ));
        }
        out
    }
}

/// The windows of one recording: (first frame, target label), for every start `step`
/// apart whose next frame has a label.
pub fn windows(labels: &[Option<usize>], frames: usize, step: usize) -> Vec<(usize, usize)> {
    let n = frames.min(labels.len());
    (0..n.saturating_sub(WINDOW))
        .step_by(step.max(1))
        .filter_map(|start| labels[start + WINDOW].map(|target| (start, target)))
        .collect()
}

/// A materialised dataset: `x` is n × 30 × 28 (row-major), `y` the target labels, and per
/// window its participant (and their group), video and first frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    pub x: Vec<f32>,
    pub y: Vec<u32>,
    pub participant: Vec<String>,
    pub group: Vec<Group>,
    pub video: Vec<VideoId>,
    pub start: Vec<u32>,
}

impl Samples {
    pub fn len(&self) -> usize {
        self.y.len()
    }

    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Adds one recording's windows over its video's features.
    pub fn push_recording(
        &mut self,
        features: &[[f32; FEATURES]],
        labels: &[Option<usize>],
        step: usize,
        (participant, group): (&str, Group),
        video: VideoId,
    ) {
        for (start, target) in windows(labels, features.len(), step) {
            for f in &features[start..start + WINDOW] {
                self.x.extend_from_slice(f);
            }
            self.y.push(target as u32);
            self.participant.push(participant.to_owned());
            self.group.push(group);
            self.video.push(video);
            self.start.push(start as u32);
        }
    }

    /// Samples per label (in the set's order).
    pub fn per_class(&self, labels: usize) -> Vec<usize> {
        let mut out = vec![0; labels];
        for y in &self.y {
            out[*y as usize] += 1;
        }
        out
    }

    /// Every participant with a window and their group, in code order.
    pub fn people(&self) -> Vec<(String, Group)> {
        let mut out: std::collections::BTreeMap<&str, Group> = Default::default();
        for (p, g) in self.participant.iter().zip(&self.group) {
            out.insert(p, *g);
        }
        out.into_iter().map(|(p, g)| (p.to_owned(), g)).collect()
    }

    /// Samples per participant, in code order.
    pub fn per_participant(&self) -> Vec<(String, usize)> {
        let mut out: std::collections::BTreeMap<&str, usize> = Default::default();
        for p in &self.participant {
            *out.entry(p).or_default() += 1;
        }
        out.into_iter().map(|(k, v)| (k.to_owned(), v)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_is_30_frames_and_its_target_the_next_frames_label() {
        // 40 frames; frame 35 has no label.
        let labels: Vec<Option<usize>> = (0..40).map(|k| (k != 35).then_some(k % 5)).collect();
        let w = windows(&labels, 40, 1);
        // Starts 0..9 (start + 30 < 40), without start 5 (its target frame 35 is missing).
        assert_eq!(w.len(), 9);
        assert_eq!(w[0], (0, 0));
        assert!(w.iter().all(|(s, _)| *s != 5));
        assert_eq!(windows(&labels, 40, 4), vec![(0, 0), (4, 4), (8, 3)]);
        let features: Vec<[f32; FEATURES]> = (0..40).map(|k| [k as f32; FEATURES]).collect();
        let mut s = Samples::default();
        s.push_recording(&features, &labels, 10, ("C01", Group::Child), VideoId(1));
        assert_eq!(s.len(), 1);
        assert_eq!(s.x.len(), WINDOW * FEATURES);
        assert_eq!((s.x[0], s.x[WINDOW * FEATURES - 1]), (0.0, 29.0));
        assert_eq!(s.per_class(5), vec![1, 0, 0, 0, 0]);
    }

    #[test]
    fn the_papers_eight_configurations() {
        let specs = DatasetSpec::paper(LabelSet::L13);
        assert_eq!(specs.len(), 8);
        assert!(specs[0].0.starts_with("children, animation"));
        assert!(specs.iter().all(|(_, s)| s.set == LabelSet::L13));
        let both = &specs[4].1;
        assert!(both.takes(Group::Adult, "A01", VideoId(1), VideoKind::Animation));
        assert!(!both.takes(Group::Adult, "A01", VideoId(2), VideoKind::LiveAction));
    }
}

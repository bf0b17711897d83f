//! Gaze-behaviour metrics of one label sequence (docs/ARCHITECTURE.md, "Gaze metrics"): with missing
//! and `none` frames dropped, the longest run of one label (Max Label Frame), the number of
//! run changes (Total Label Shifts) and the mean run length (Mean Label Frame); also each
//! label's share of the kept frames and the label-to-label transition counts.
//!
//! The paper's rule bridges every gap: A, two seconds of blink, A is one run. The labelling
//! rule may instead split runs at gaps (missing or `none` frames) longer than some time; a
//! run resumed after such a gap is a new run, and counts as a shift even on the same label.

use serde::Serialize;

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Metrics {
    /// Frames kept (labelled, not missing or `none`).
    pub frames: usize,
    pub max_label_frame: usize,
    pub total_label_shifts: usize,
    pub mean_label_frame: f64,
    /// Per label (in the label set's order), its share of the kept frames.
    pub dwell_share: Vec<f64>,
    /// `transitions[a][b]`: how often label `a` was followed by a different label `b`.
    pub transitions: Vec<Vec<usize>>,
}

/// `labels` holds per frame the index of its label among `n_labels`, or `None` for
/// missing and `none` frames; a gap of more than `split_after` frames (`None`: never, the
/// paper's rule) ends a run.
pub fn metrics(labels: &[Option<usize>], n_labels: usize, split_after: Option<f64>) -> Metrics {
    let mut transitions = vec![vec![0; n_labels]; n_labels];
    let mut counts = vec![0usize; n_labels];
    let (mut runs, mut longest, mut current) = (0usize, 0usize, 0usize);
    let (mut previous, mut gap) = (None::<usize>, 0usize);
    for &l in labels {
        let Some(l) = l else {
            gap += 1;
            continue;
        };
        counts[l] += 1;
        let split = split_after.is_some_and(|limit| gap as f64 > limit);
        match previous {
            Some(p) if p != l => {
                transitions[p][l] += 1;
                current = 0;
            }
            Some(_) if split => current = 0,
            _ => {}
        }
        if current == 0 {
            runs += 1;
        }
        current += 1;
        longest = longest.max(current);
        (previous, gap) = (Some(l), 0);
    }
    let frames = counts.iter().sum();
    Metrics {
        frames,
        max_label_frame: longest,
        total_label_shifts: runs.saturating_sub(1),
        mean_label_frame: if runs == 0 {
            0.0
        } else {
            frames as f64 / runs as f64
        },
        dwell_share: counts
            .iter()
            .map(|c| {
                if frames == 0 {
                    0.0
                } else {
                    *c as f64 / frames as f64
                }
            })
            .collect(),
        transitions,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_counted_over_the_kept_frames_only() {
        // 0 0 _ 0 1 1 1 _ _ 2 0 : missing frames inside a run do not split it.
        let seq = [
            Some(0),
            Some(0),
            None,
            Some(0),
            Some(1),
            Some(1),
            Some(1),
            None,
            None,
            Some(2),
            Some(0),
        ];
        let m = metrics(&seq, 3, None);
        assert_eq!(m.frames, 8);
        assert_eq!(m.max_label_frame, 3);
        assert_eq!(m.total_label_shifts, 3);
        assert_eq!(m.mean_label_frame, 2.0);
        assert_eq!(m.transitions[0][1], 1);
        assert_eq!(m.transitions[1][2], 1);
        assert_eq!(m.transitions[2][0], 1);
        assert_eq!(m.dwell_share, vec![4.0 / 8.0, 3.0 / 8.0, 1.0 / 8.0]);
    }

    #[test]
    fn runs_split_at_gaps_longer_than_the_rules_limit_and_only_then() {
        // A A, 60 missing frames (2 s at 30 fps), A A A, 3 missing, B.
        let mut seq = vec![Some(0), Some(0)];
        seq.extend([None; 60]);
        seq.extend([Some(0); 3]);
        seq.extend([None; 3]);
        seq.push(Some(1));
        let paper = metrics(&seq, 2, None);
        assert_eq!(
            (
                paper.max_label_frame,
                paper.total_label_shifts,
                paper.mean_label_frame
            ),
            (5, 1, 3.0),
            "the paper's rule bridges the blink"
        );
        // Split after 1 s (30 frames at 30 fps): the 2 s blink splits, the 100 ms one not.
        let split = metrics(&seq, 2, Some(30.0));
        assert_eq!(
            (
                split.max_label_frame,
                split.total_label_shifts,
                split.mean_label_frame
            ),
            (3, 2, 2.0)
        );
        assert_eq!(
            split.transitions[0][1], 1,
            "only label changes are transitions"
        );
        assert_eq!(
            metrics(&seq, 2, Some(60.0)).total_label_shifts,
            1,
            "60 frames is not more than 60"
        );
    }

    #[test]
    fn an_empty_sequence_has_no_runs() {
        let m = metrics(&[None, None], 5, None);
        assert_eq!(
            (m.frames, m.total_label_shifts, m.max_label_frame),
            (0, 0, 0)
        );
        assert_eq!(m.mean_label_frame, 0.0);
    }
}

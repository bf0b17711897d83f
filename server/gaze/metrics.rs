//! Gaze-behaviour metrics of one label sequence (docs/ARCHITECTURE.md, "Gaze metrics"): with missing
//! and `none` frames dropped, the longest run of one label (Max Label Frame), the number of
//! label changes (Total Label Shifts) and the mean run length (Mean Label Frame); also each
//! label's share of the kept frames and the label-to-label transition counts.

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
/// missing and `none` frames.
pub fn metrics(labels: &[Option<usize>], n_labels: usize) -> Metrics {
    let kept: Vec<usize> = labels.iter().flatten().copied().collect();
    let mut transitions = vec![vec![0; n_labels]; n_labels];
    let mut counts = vec![0usize; n_labels];
    let (mut runs, mut longest, mut current) = (0usize, 0usize, 0usize);
    for (i, &l) in kept.iter().enumerate() {
        counts[l] += 1;
        if i > 0 && kept[i - 1] != l {
            transitions[kept[i - 1]][l] += 1;
            current = 0;
        }
        if current == 0 {
            runs += 1;
        }
        current += 1;
        longest = longest.max(current);
    }
    let frames = kept.len();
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
        let m = metrics(&seq, 3);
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
    fn an_empty_sequence_has_no_runs() {
        let m = metrics(&[None, None], 5);
        assert_eq!(
            (m.frames, m.total_label_shifts, m.max_label_frame),
            (0, 0, 0)
        );
        assert_eq!(m.mean_label_frame, 0.0);
    }
}

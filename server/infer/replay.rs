//! A model replayed over a video: its decision for every frame from the 31st on (the
//! window of the 30 frames before it, as in training), beside where the participants
//! looked, and how often the two agree.

use serde::Serialize;

use crate::learn::WINDOW;

/// One frame of a replay.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ReplayFrame {
    pub frame: usize,
    /// The model's label index; none for the first 30 frames.
    pub target: Option<usize>,
    /// Participants with a label (a region) at this frame.
    pub labelled: usize,
    /// … of whom looked where the model would.
    pub agreeing: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Agreement {
    /// Share of (frame, participant) labels that are the model's target.
    pub model: f64,
    /// Share of pairs of participants looking at the same label, on the same frames: how
    /// often people agree with each other.
    pub people: f64,
    /// Per participant (in the order given): the share of their labels that are the model's.
    pub participants: Vec<f64>,
}

/// The replay of `targets` (the model's label for frames 30, 31, …) against `people`'s label
/// indices per frame, over `frames` frames.
pub fn replay(
    targets: &[usize],
    people: &[Vec<Option<usize>>],
    frames: usize,
) -> (Vec<ReplayFrame>, Agreement) {
    let mut rows = Vec::with_capacity(frames);
    let (mut agree, mut labelled, mut pairs_same, mut pairs) = (0usize, 0usize, 0usize, 0usize);
    let mut per_person = vec![(0usize, 0usize); people.len()];
    for frame in 0..frames {
        let target = frame
            .checked_sub(WINDOW)
            .and_then(|k| targets.get(k))
            .copied();
        let mut row = ReplayFrame {
            frame,
            target,
            labelled: 0,
            agreeing: 0,
        };
        if let Some(t) = target {
            let mut counts = std::collections::HashMap::<usize, usize>::new();
            for (p, labels) in people.iter().enumerate() {
                if let Some(Some(l)) = labels.get(frame) {
                    row.labelled += 1;
                    *counts.entry(*l).or_default() += 1;
                    per_person[p].1 += 1;
                    if *l == t {
                        row.agreeing += 1;
                        per_person[p].0 += 1;
                    }
                }
            }
            agree += row.agreeing;
            labelled += row.labelled;
            pairs_same += counts
                .values()
                .map(|c| c * c.saturating_sub(1))
                .sum::<usize>();
            pairs += row.labelled * row.labelled.saturating_sub(1);
        }
        rows.push(row);
    }
    let share = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let agreement = Agreement {
        model: share(agree, labelled),
        people: share(pairs_same, pairs),
        participants: per_person.iter().map(|(a, n)| share(*a, *n)).collect(),
    };
    (rows, agreement)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_counts_labelled_frames_from_the_first_full_window() {
        let frames = WINDOW + 2;
        // The model says 1, then 0.
        let targets = [1, 0];
        let a: Vec<Option<usize>> = (0..frames).map(|_| Some(1)).collect();
        let mut b = a.clone();
        b[WINDOW] = None; // looked nowhere: not counted
        b[WINDOW + 1] = Some(0);
        let (rows, agreement) = replay(&targets, &[a, b], frames);
        assert_eq!(rows[WINDOW - 1].target, None);
        assert_eq!((rows[WINDOW].labelled, rows[WINDOW].agreeing), (1, 1));
        assert_eq!(
            (rows[WINDOW + 1].labelled, rows[WINDOW + 1].agreeing),
            (2, 1)
        );
        // 2 of 3 labels agree; people agreed on none of the one frame both looked.
        assert!((agreement.model - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(agreement.people, 0.0);
        assert_eq!(agreement.participants, vec![0.5, 1.0]);
    }
}

//! How far an annotator is with a video they were assigned, and who may say so.

use serde::{Deserialize, Serialize};

use super::participant::text_enum;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum AssignmentState {
    ToDo,
    InProgress,
    Done,
    /// Checked by the study's manager: only they set it.
    Reviewed,
}

text_enum!(
    AssignmentState,
    "state",
    ToDo = "to_do",
    InProgress = "in_progress",
    Done = "done",
    Reviewed = "reviewed"
);

impl AssignmentState {
    pub fn words(self) -> &'static str {
        match self {
            AssignmentState::ToDo => "to do",
            AssignmentState::InProgress => "in progress",
            AssignmentState::Done => "done",
            AssignmentState::Reviewed => "reviewed",
        }
    }

    /// Whether the assignee may set it themselves (a review is the manager's word).
    pub fn set_by_assignee(self) -> bool {
        self != AssignmentState::Reviewed
    }
}

/// How many assignments are in each state, in the states' order.
pub fn tally(states: impl IntoIterator<Item = AssignmentState>) -> Vec<(AssignmentState, usize)> {
    let mut counts = vec![0; AssignmentState::ALL.len()];
    for s in states {
        counts[AssignmentState::ALL
            .iter()
            .position(|x| *x == s)
            .unwrap_or(0)] += 1;
    }
    AssignmentState::ALL.iter().copied().zip(counts).collect()
}

/// The longest note a manager may leave with an assignment (as the schema's check).
pub const MAX_NOTE: usize = 500;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_read_back_and_only_a_manager_reviews() {
        for s in AssignmentState::ALL {
            assert_eq!(AssignmentState::parse(s.as_str()).unwrap(), *s);
        }
        assert!(AssignmentState::parse("finished").is_err());
        assert!(AssignmentState::Done.set_by_assignee());
        assert!(!AssignmentState::Reviewed.set_by_assignee());
        let t = tally([
            AssignmentState::Done,
            AssignmentState::ToDo,
            AssignmentState::Done,
        ]);
        assert_eq!(t[0], (AssignmentState::ToDo, 1));
        assert_eq!(t[2], (AssignmentState::Done, 2));
        assert_eq!(t.iter().map(|(_, n)| n).sum::<usize>(), 3);
    }
}

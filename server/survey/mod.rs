//! Questionnaires: the paper's statements, balanced assignment of video orders, statement
//! shuffling, the respondent's progress, and the results (paper Table 4). Pure.

pub mod catalogue;
mod draft;
mod import;
pub mod invitation;
pub mod respondent;
mod results;

pub use catalogue::{Ask, Language, Texts};
pub use draft::{
    Anchors, ConditionDraft, DraftError, PANEL_ID_PARAMETERS, Question, QuestionKind,
    QuestionnaireDraft, completion_link, panel_id,
};
pub use import::{ImportedResponse, parse_import};

pub use results::{Answers, ConditionSummary, OrderCheck, Results, StatementResult, results};

use serde::{Deserialize, Serialize};

/// The ten statements of the paper's Table 1, verbatim.
pub const PAPER_STATEMENTS: [&str; 10] = [
    "I feel satisfied with the interaction of the robot in the video.",
    "I'm satisfied with the robot's coordination with people's movements in the video.",
    "In my opinion, the robot demonstrates a good understanding of the people in the video.",
    "I believe the robot in the video is a great social companion.",
    "The robot's interaction with the people in the video felt remarkably human-like to me.",
    "The robot in the video appears so lifelike that I can easily imagine it as a living being.",
    "The robot in the video pays good attention to the people around it.",
    "The robot behaved intelligently in the video.",
    "The robot in the video responded adeptly to the actions of the people.",
    "The robot in the video exhibited a solid understanding of the people's actions.",
];

/// The most videos one questionnaire compares: every respondent watches each of them, and a
/// Latin square of eight is already sixteen orders at most. Neutral names run Video A–H.
pub const MAX_CONDITIONS: usize = 8;

/// The rows of a balanced Latin square (Williams design) for `m` conditions: each condition
/// appears once in each position and follows every other equally often. An odd `m` needs the
/// mirrored rows too. Two conditions give AB and BA.
pub fn latin_square(m: usize) -> Vec<Vec<usize>> {
    let first: Vec<usize> = (0..m)
        .map(|j| {
            if j % 2 == 1 {
                j.div_ceil(2)
            } else {
                (m - j / 2) % m
            }
        })
        .collect();
    let mut rows: Vec<Vec<usize>> = (0..m)
        .map(|i| first.iter().map(|c| (c + i) % m).collect())
        .collect();
    if m % 2 == 1 {
        let mirrored: Vec<Vec<usize>> = rows
            .iter()
            .map(|r| r.iter().rev().copied().collect())
            .collect();
        rows.extend(mirrored);
    }
    rows
}

/// The order for a new respondent: the row with the fewest complete-or-active responses
/// (the first of them on a tie), so orders stay balanced rather than left to chance.
pub fn least_used(loads: &[usize]) -> usize {
    loads
        .iter()
        .enumerate()
        .min_by_key(|(_, n)| **n)
        .map_or(0, |(i, _)| i)
}

/// A random permutation of `0..n` (Fisher–Yates), for the statement order per video.
pub fn shuffled(n: usize) -> Vec<usize> {
    let mut seed = [0u8; 8];
    getrandom::fill(&mut seed).expect("the operating system's random source is available");
    let mut state = u64::from_le_bytes(seed) | 1;
    let mut next = || {
        // xorshift64*: plenty for shuffling ten statements.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = (next() % (i as u64 + 1)) as usize;
        p.swap(i, j);
    }
    p
}

/// Where a respondent is. Stored as text: `demographics`, `video:K`, `statements:K`,
/// `review:K:R`, `done`, with K the position in their video order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stage {
    Demographics,
    Video(usize),
    Statements(usize),
    /// Back at the statements of video `at`, already answered, from those of video
    /// `resume`: answering goes forward through the answered pages to `resume` again,
    /// without watching the videos in between a second time.
    Review {
        at: usize,
        resume: usize,
    },
    Done,
}

impl Stage {
    pub fn encode(self) -> String {
        match self {
            Stage::Demographics => "demographics".into(),
            Stage::Video(k) => format!("video:{k}"),
            Stage::Statements(k) => format!("statements:{k}"),
            Stage::Review { at, resume } => format!("review:{at}:{resume}"),
            Stage::Done => "done".into(),
        }
    }

    pub fn decode(s: &str) -> Option<Stage> {
        match s {
            "demographics" => Some(Stage::Demographics),
            "done" => Some(Stage::Done),
            _ => {
                let (kind, k) = s.split_once(':')?;
                if let Some((at, resume)) = k.split_once(':').filter(|_| kind == "review") {
                    let (at, resume) = (at.parse().ok()?, resume.parse().ok()?);
                    return (at < resume).then_some(Stage::Review { at, resume });
                }
                let k = k.parse().ok()?;
                match kind {
                    "video" => Some(Stage::Video(k)),
                    "statements" => Some(Stage::Statements(k)),
                    _ => None,
                }
            }
        }
    }

    /// The stage after this one, with `videos` videos to watch.
    pub fn next(self, videos: usize) -> Stage {
        match self {
            Stage::Demographics => Stage::Video(0),
            Stage::Video(k) => Stage::Statements(k),
            Stage::Statements(k) if k + 1 < videos => Stage::Video(k + 1),
            Stage::Review { at, resume } if at + 1 == resume => Stage::Statements(resume),
            Stage::Review { at, resume } => Stage::Review { at: at + 1, resume },
            _ => Stage::Done,
        }
    }

    /// The previous video's statements, answers kept, from a page of statements after the
    /// first; none from anywhere else.
    pub fn back(self) -> Option<Stage> {
        match self {
            Stage::Statements(k) if k > 0 => Some(Stage::Review {
                at: k - 1,
                resume: k,
            }),
            Stage::Review { at, resume } if at > 0 => Some(Stage::Review { at: at - 1, resume }),
            _ => None,
        }
    }

    /// The position in the video order whose statements this stage asks, if it asks any.
    pub fn statements(self) -> Option<usize> {
        match self {
            Stage::Statements(k) | Stage::Review { at: k, .. } => Some(k),
            _ => None,
        }
    }

    /// The stage shown as step `step` of [`Stage::progress`], for a preview that walks the
    /// pages without a response.
    pub fn at_step(step: usize, videos: usize) -> Option<Stage> {
        let (_, total) = Stage::Done.progress(videos);
        match step {
            1 => Some(Stage::Demographics),
            s if s == total => Some(Stage::Done),
            s if s >= 2 && s < total => Some(if s % 2 == 0 {
                Stage::Video((s - 2) / 2)
            } else {
                Stage::Statements((s - 3) / 2)
            }),
            _ => None,
        }
    }

    /// Steps done out of all steps, for the progress bar.
    pub fn progress(self, videos: usize) -> (usize, usize) {
        let total = 2 + 2 * videos;
        let done = match self {
            Stage::Demographics => 1,
            Stage::Video(k) => 2 + 2 * k,
            Stage::Statements(k) | Stage::Review { at: k, .. } => 3 + 2 * k,
            Stage::Done => total,
        };
        (done, total)
    }
}

/// A Likert answer from a form: 1 … 5.
pub fn likert(raw: &str) -> Option<u8> {
    raw.trim().parse().ok().filter(|v| (1..=5).contains(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_revisits_answered_pages_and_forward_skips_the_videos_already_watched() {
        let from = Stage::Statements(2);
        let once = from.back().unwrap();
        assert_eq!(once, Stage::Review { at: 1, resume: 2 });
        let twice = once.back().unwrap();
        assert_eq!(twice, Stage::Review { at: 0, resume: 2 });
        assert_eq!(
            twice.back(),
            None,
            "nothing before the first video's statements"
        );
        assert_eq!(Stage::Statements(0).back(), None);
        assert_eq!(Stage::Video(1).back(), None, "not from a video");
        assert_eq!(twice.next(3), once);
        assert_eq!(once.next(3), Stage::Statements(2));
        assert_eq!(twice.statements(), Some(0));
        assert_eq!(twice.progress(3), Stage::Statements(0).progress(3));
        for s in [once, twice] {
            assert_eq!(Stage::decode(&s.encode()), Some(s));
        }
        assert_eq!(Stage::decode("review:2:1"), None, "forward only");
    }

    #[test]
    fn two_conditions_alternate_ab_and_ba() {
        assert_eq!(latin_square(2), vec![vec![0, 1], vec![1, 0]]);
    }

    #[test]
    fn a_balanced_latin_square_puts_each_condition_once_in_each_position_and_balances_carry_over() {
        for m in 2..=6 {
            let rows = latin_square(m);
            assert_eq!(rows.len(), if m % 2 == 0 { m } else { 2 * m });
            for pos in 0..m {
                let mut seen: Vec<usize> = rows.iter().map(|r| r[pos]).collect();
                seen.sort();
                seen.dedup();
                assert_eq!(seen.len(), m, "m={m} position {pos}");
            }
            let mut follows = vec![vec![0; m]; m];
            for r in &rows {
                for w in r.windows(2) {
                    follows[w[0]][w[1]] += 1;
                }
            }
            let counts: Vec<usize> = (0..m)
                .flat_map(|a| (0..m).filter(move |b| *b != a).map(move |b| (a, b)))
                .map(|(a, b)| follows[a][b])
                .collect();
            assert!(counts.iter().all(|c| *c == counts[0]), "m={m}: {follows:?}");
        }
    }

    #[test]
    fn the_least_used_order_goes_next() {
        assert_eq!(least_used(&[3, 2]), 1);
        assert_eq!(least_used(&[2, 2]), 0);
    }

    #[test]
    fn shuffles_are_permutations() {
        let mut p = shuffled(10);
        p.sort();
        assert_eq!(p, (0..10).collect::<Vec<_>>());
    }

    #[test]
    fn stages_run_consent_to_thanks() {
        let mut s = Stage::Demographics;
        let mut seen = vec![s];
        while s != Stage::Done {
            s = s.next(2);
            seen.push(s);
        }
        assert_eq!(
            seen,
            [
                Stage::Demographics,
                Stage::Video(0),
                Stage::Statements(0),
                Stage::Video(1),
                Stage::Statements(1),
                Stage::Done
            ]
        );
        for s in seen {
            assert_eq!(Stage::decode(&s.encode()), Some(s));
        }
        assert_eq!(Stage::decode("video:x"), None);
        for step in 1..=6 {
            let stage = Stage::at_step(step, 2).unwrap();
            assert_eq!(stage.progress(2).0, step, "{stage:?}");
        }
        assert_eq!(Stage::at_step(0, 2), None);
        assert_eq!(Stage::at_step(7, 2), None);
        assert_eq!(likert("5"), Some(5));
        assert_eq!(likert("6"), None);
    }
}

//! When did the video start on the tracker's clock: an onset message (first match of a
//! list of patterns), per-frame `!V VFRAME n` messages, or the block start plus an offset.

use serde::{Deserialize, Serialize};

use crate::eyelink::{Block, Message};

/// How to find a block's video onset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct OnsetRule {
    /// Message texts that mark the onset (a message matches when it starts with one).
    pub patterns: Vec<String>,
    /// Used when no message matches: the onset is the block's first sample plus this.
    pub fallback_offset_ms: Option<f64>,
}

impl Default for OnsetRule {
    fn default() -> Self {
        OnsetRule {
            patterns: [
                "VIDEO_START",
                "VIDEO_ONSET",
                "MOVIE_START",
                "!V VFRAME 1 ",
                "SYNCTIME",
            ]
            .map(String::from)
            .to_vec(),
            fallback_offset_ms: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Onset {
    /// Tracker time of the video's first frame.
    pub time: f64,
    /// Index of the first sample at or after it.
    pub sample: usize,
    /// What gave the onset, for the quality page ("message 'VIDEO_START'", …).
    pub source: String,
}

/// The messages inside a block's time span.
pub fn block_messages<'a>(
    block: &Block,
    messages: &'a [Message],
) -> impl Iterator<Item = &'a Message> {
    let (start, end) = (block.start, block.end_or_last());
    messages
        .iter()
        .filter(move |m| m.time >= start && m.time <= end)
}

/// `!V VFRAME <n> …` with frame number `n` (1-based, as Experiment Builder numbers them).
fn vframe(text: &str) -> Option<u64> {
    text.strip_prefix("!V VFRAME ")?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

pub fn find_onset(
    block: &Block,
    messages: &[Message],
    rule: &OnsetRule,
    fps: f64,
) -> Option<Onset> {
    let in_block: Vec<&Message> = block_messages(block, messages).collect();
    // Per-frame messages beat a single onset: the first one, moved back to frame 1.
    let found = in_block
        .iter()
        .find_map(|m| {
            vframe(&m.text).map(|n| {
                (
                    m.time - (n.saturating_sub(1)) as f64 * 1000.0 / fps,
                    format!("!V VFRAME {n} message"),
                )
            })
        })
        .or_else(|| {
            rule.patterns.iter().find_map(|p| {
                in_block
                    .iter()
                    .find(|m| m.text.starts_with(p.as_str()))
                    .map(|m| (m.time, format!("message '{}'", m.text)))
            })
        })
        .or_else(|| {
            rule.fallback_offset_ms.map(|off| {
                (
                    block.time.first().copied().unwrap_or(block.start) + off,
                    format!("block start + {off} ms"),
                )
            })
        })?;
    let (time, source) = found;
    let sample = block.time.partition_point(|t| *t < time);
    (sample < block.samples()).then_some(Onset {
        time,
        sample,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block() -> Block {
        Block {
            start: 1000.0,
            end: Some(1100.0),
            rate_hz: 1000.0,
            time: (1000..=1100).map(f64::from).collect(),
            ..Block::default()
        }
    }

    fn msg(time: f64, text: &str) -> Message {
        Message {
            time,
            text: text.into(),
        }
    }

    #[test]
    fn an_onset_message_inside_the_block_wins() {
        let messages = [
            msg(900.0, "VIDEO_START"),
            msg(1010.0, "TRIALID 1"),
            msg(1020.0, "VIDEO_START animation.mp4"),
        ];
        let onset = find_onset(&block(), &messages, &OnsetRule::default(), 30.0).unwrap();
        assert_eq!((onset.time, onset.sample), (1020.0, 20));
        assert!(onset.source.contains("VIDEO_START"));
    }

    #[test]
    fn per_frame_messages_are_moved_back_to_frame_one() {
        let messages = [
            msg(1050.0, "!V VFRAME 2 0 0 movie.avi"),
            msg(1083.0, "!V VFRAME 3 0 0 movie.avi"),
        ];
        let onset = find_onset(&block(), &messages, &OnsetRule::default(), 30.0).unwrap();
        assert!((onset.time - (1050.0 - 1000.0 / 30.0)).abs() < 1e-9);
    }

    #[test]
    fn without_a_message_the_fallback_offset_applies_or_nothing_is_found() {
        let rule = OnsetRule {
            fallback_offset_ms: Some(5.0),
            ..OnsetRule::default()
        };
        assert_eq!(find_onset(&block(), &[], &rule, 30.0).unwrap().sample, 5);
        assert_eq!(find_onset(&block(), &[], &OnsetRule::default(), 30.0), None);
    }
}

//! Samples to video frames on the sample clock (docs/ARCHITECTURE.md, "Gaze"): with i the sample's
//! index counted from the onset, sample i belongs to frame k when
//! ⌊k·rate/fps⌋ ≤ i < ⌊(k+1)·rate/fps⌋ — at 1000 Hz and 30 fps the paper's 33/33/34
//! samples per three frames. A frame's gaze is the mean of its valid samples.

use serde::{Deserialize, Serialize};

use crate::eyelink::{Block, Eye, EyeTrack, Validation, latest_validation};

/// Which eye's samples make a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EyeChoice {
    Left,
    Right,
    /// The mean of both eyes where both are valid, else the one that is.
    Average,
    /// The eye with the smaller validation error (the recorded eye when there is one).
    #[default]
    Best,
}

/// Where the video was shown, in screen pixels (inclusive corners, as `DISPLAY_COORDS`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Screen {
    pub left: f64,
    pub top: f64,
    pub right: f64,
    pub bottom: f64,
}

impl Screen {
    pub fn from_coords([left, top, right, bottom]: [f64; 4]) -> Screen {
        Screen {
            left,
            top,
            right,
            bottom,
        }
    }

    fn contains(&self, x: f32, y: f32) -> bool {
        let (x, y) = (f64::from(x), f64::from(y));
        x >= self.left && x <= self.right + 1.0 && y >= self.top && y <= self.bottom + 1.0
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct FrameOptions {
    pub fps: f64,
    pub frame_count: usize,
    pub eye: EyeChoice,
    /// A frame with a smaller share of valid samples is missing (default 0.5).
    pub min_valid: f64,
    /// The whole screen: samples outside it are dropped.
    pub screen: Screen,
    /// Where on the screen the video was shown (default: the whole screen).
    pub video_rect: Screen,
    pub video_width: f64,
    pub video_height: f64,
}

/// One video frame's gaze in video pixels; `x`/`y` are `None` when the frame is missing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GazeFrame {
    pub x: Option<f32>,
    pub y: Option<f32>,
    /// Share of the frame's samples that were valid.
    pub valid: f32,
}

/// The eye that `choice` resolves to for a block, given the session's validations.
pub fn resolve_eye(block: &Block, choice: EyeChoice, validations: &[Validation]) -> EyeChoice {
    match (choice, block.left.is_some(), block.right.is_some()) {
        (_, true, false) => EyeChoice::Left,
        (_, false, true) => EyeChoice::Right,
        (EyeChoice::Best, true, true) => {
            // The latest validation of each eye before the block started.
            let error = |eye: Eye| {
                latest_validation(validations, Some(eye), block.start)
                    .map_or(f64::INFINITY, |v| v.avg_deg)
            };
            if error(Eye::Right) < error(Eye::Left) {
                EyeChoice::Right
            } else {
                EyeChoice::Left
            }
        }
        (other, ..) => other,
    }
}

fn sample_at(track: Option<&EyeTrack>, i: usize, screen: &Screen) -> Option<(f32, f32)> {
    let t = track?;
    (t.valid(i) && screen.contains(t.x[i], t.y[i])).then(|| (t.x[i], t.y[i]))
}

/// Gaze per video frame for `block`, whose video started at sample index `onset`.
pub fn gaze_frames(
    block: &Block,
    onset: usize,
    eye: EyeChoice,
    opts: &FrameOptions,
) -> Vec<GazeFrame> {
    let per_sample = block.rate_hz / opts.fps;
    let r = &opts.video_rect;
    let (sx, sy) = (
        opts.video_width / (r.right - r.left + 1.0),
        opts.video_height / (r.bottom - r.top + 1.0),
    );
    (0..opts.frame_count)
        .map(|k| {
            let from = onset + (k as f64 * per_sample).floor() as usize;
            let to = onset + ((k + 1) as f64 * per_sample).floor() as usize;
            let expected = to - from;
            let (mut n, mut x, mut y) = (0usize, 0f64, 0f64);
            for i in from..to.min(block.samples()) {
                let (l, rr) = (
                    sample_at(block.left.as_ref(), i, &opts.screen),
                    sample_at(block.right.as_ref(), i, &opts.screen),
                );
                let point = match eye {
                    EyeChoice::Left => l,
                    EyeChoice::Right => rr,
                    _ => match (l, rr) {
                        (Some(a), Some(b)) => Some(((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0)),
                        (a, b) => a.or(b),
                    },
                };
                if let Some((px, py)) = point {
                    n += 1;
                    x += f64::from(px);
                    y += f64::from(py);
                }
            }
            let valid = if expected == 0 {
                0.0
            } else {
                n as f64 / expected as f64
            };
            if n == 0 || valid < opts.min_valid {
                return GazeFrame {
                    x: None,
                    y: None,
                    valid: valid as f32,
                };
            }
            let (mx, my) = (x / n as f64, y / n as f64);
            GazeFrame {
                x: Some(((mx - r.left) * sx) as f32),
                y: Some(((my - r.top) * sy) as f32),
                valid: valid as f32,
            }
        })
        .collect()
}

/// Samples per frame for the first `frames` frames: the split the rule above gives.
pub fn samples_per_frame(rate_hz: f64, fps: f64, frames: usize) -> Vec<usize> {
    let per = rate_hz / fps;
    (0..frames)
        .map(|k| ((k + 1) as f64 * per).floor() as usize - (k as f64 * per).floor() as usize)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(rate: f64, xs: Vec<f32>) -> Block {
        let n = xs.len();
        Block {
            rate_hz: rate,
            time: (0..n).map(|i| i as f64 * 1000.0 / rate).collect(),
            left: Some(EyeTrack {
                y: vec![540.0; n],
                pupil: vec![500.0; n],
                x: xs,
            }),
            ..Block::default()
        }
    }

    fn opts(frames: usize) -> FrameOptions {
        let screen = Screen {
            left: 0.0,
            top: 0.0,
            right: 1919.0,
            bottom: 1079.0,
        };
        FrameOptions {
            fps: 30.0,
            frame_count: frames,
            eye: EyeChoice::Best,
            min_valid: 0.5,
            screen,
            video_rect: screen,
            video_width: 1920.0,
            video_height: 1080.0,
        }
    }

    #[test]
    fn at_1000_hz_and_30_fps_frames_take_33_33_34_samples() {
        assert_eq!(samples_per_frame(1000.0, 30.0, 6), [33, 33, 34, 33, 33, 34]);
        assert_eq!(
            samples_per_frame(1000.0, 30.0, 3600).iter().sum::<usize>(),
            120_000
        );
        assert_eq!(samples_per_frame(500.0, 30.0, 3), [16, 17, 17]);
    }

    #[test]
    fn two_minutes_at_1000_hz_become_3600_frames_averaging_their_own_samples() {
        // Sample i sits at x = frame number of i under the sample-clock rule.
        let split = samples_per_frame(1000.0, 30.0, 3600);
        let xs: Vec<f32> = split
            .iter()
            .enumerate()
            .flat_map(|(k, &n)| std::iter::repeat_n((k % 1000) as f32 + 10.0, n))
            .collect();
        assert_eq!(xs.len(), 120_000);
        let frames = gaze_frames(&block(1000.0, xs), 0, EyeChoice::Left, &opts(3600));
        assert_eq!(frames.len(), 3600);
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(
                f.x,
                Some((k % 1000) as f32 + 10.0),
                "frame {k} mixes samples of another frame"
            );
            assert_eq!(f.valid, 1.0);
        }
    }

    #[test]
    fn frames_with_too_few_valid_samples_are_missing_and_off_screen_samples_dropped() {
        let mut xs = vec![100.0f32; 100];
        for x in xs.iter_mut().take(20) {
            *x = f32::NAN; // a blink over most of frame 0
        }
        for x in xs.iter_mut().skip(33).take(10) {
            *x = 5000.0; // off-screen in frame 1
        }
        let frames = gaze_frames(&block(1000.0, xs), 0, EyeChoice::Left, &opts(3));
        assert_eq!(frames[0].x, None, "13 of 33 valid is under half");
        assert_eq!(frames[1].x, Some(100.0));
        assert!((frames[1].valid - 23.0 / 33.0).abs() < 1e-6);
        assert_eq!(frames[2].x, Some(100.0));
    }

    #[test]
    fn the_onset_shifts_frame_zero_and_frames_after_the_data_are_missing() {
        let xs: Vec<f32> = (0..200).map(|i| if i < 50 { 1.0 } else { 2.0 }).collect();
        let frames = gaze_frames(&block(1000.0, xs), 50, EyeChoice::Left, &opts(6));
        assert_eq!(frames[0].x, Some(2.0));
        assert_eq!(frames[5].x, None, "samples end at 150 after the onset");
    }

    #[test]
    fn screen_coordinates_map_into_the_video_rectangle() {
        let mut o = opts(1);
        o.video_rect = Screen {
            left: 320.0,
            top: 180.0,
            right: 1599.0,
            bottom: 899.0,
        };
        o.video_width = 640.0;
        o.video_height = 360.0;
        let frames = gaze_frames(&block(1000.0, vec![960.0; 40]), 0, EyeChoice::Left, &o);
        assert_eq!(
            (frames[0].x, frames[0].y),
            (Some(320.0), Some((540.0 - 180.0) * 0.5))
        );
    }
}

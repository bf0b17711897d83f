//! Samples to video frames on the sample clock (docs/ARCHITECTURE.md, "Gaze"): with i the sample's
//! slot counted from the onset by its timestamp, sample i belongs to frame k when
//! ⌊k·rate/fps⌋ ≤ i < ⌊(k+1)·rate/fps⌋ (`clock`, in exact arithmetic) — at 1000 Hz and
//! 30 fps the paper's 33/33/34 samples per three frames. A frame's gaze is the mean of its
//! valid samples; a frame's expected count includes samples the tracker dropped.

use serde::{Deserialize, Serialize};

use super::clock::Clock;
use super::sync::Onset;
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

crate::study::text_enum!(
    EyeChoice,
    "eye",
    Left = "left",
    Right = "right",
    Average = "average",
    Best = "best"
);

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

    /// A screen point in the pixels of a `width` × `height` video shown in this rectangle.
    pub fn to_video(&self, x: f64, y: f64, width: f64, height: f64) -> (f32, f32) {
        let sx = width / (self.right - self.left + 1.0);
        let sy = height / (self.bottom - self.top + 1.0);
        (((x - self.left) * sx) as f32, ((y - self.top) * sy) as f32)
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

/// A stretch inside the video with no sample lines: samples the tracker dropped (not
/// samples without gaze, which the file still lists), or, with `end`, the rest of the
/// video after the block's last sample. Times from the video's onset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Gap {
    pub at_ms: f64,
    pub duration_ms: f64,
    pub samples: usize,
    /// The samples stop here before the video does (the block ended or the file was cut).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub end: bool,
}

/// A block's gaze per video frame and the gaps its samples' timestamps showed.
#[derive(Debug, Clone, PartialEq)]
pub struct Placed {
    pub frames: Vec<GazeFrame>,
    pub gaps: Vec<Gap>,
}

/// Gaze per video frame for `block`, whose video started at `onset`.
///
/// Each sample is placed by its timestamp on the sample clock (slot = time since the onset
/// sample × rate), so dropped sample lines leave their frames short of samples instead of
/// shifting every later frame. A time equal to the previous one takes the next slot: old
/// 2 kHz files stamp whole milliseconds, two samples each. When the onset sample comes a
/// whole sample period or more after the onset itself, the samples across the onset were
/// dropped: the slots before it are a gap, not a shift of every frame.
pub fn gaze_frames(block: &Block, onset: &Onset, eye: EyeChoice, opts: &FrameOptions) -> Placed {
    let clock = Clock::new(block.rate_hz, opts.fps);
    let period_ms = 1000.0 / block.rate_hz;
    let r = &opts.video_rect;
    let video_slots = clock.frame_start(opts.frame_count);
    let mut sums = vec![(0usize, 0f64, 0f64); opts.frame_count];
    let mut gaps = Vec::new();
    let t0 = block.time.get(onset.sample).copied().unwrap_or_default();
    // Whole periods between the onset and its first sample: 0 unless samples were lost.
    let lead = ((t0 - onset.time) / period_ms + 1e-6).floor().max(0.0) as usize;
    if lead > 0 && onset.sample < block.samples() {
        let missing = lead.min(video_slots);
        gaps.push(Gap {
            at_ms: 0.0,
            duration_ms: missing as f64 * period_ms,
            samples: missing,
            end: false,
        });
    }
    let mut previous: Option<usize> = lead.checked_sub(1);
    for i in onset.sample..block.samples() {
        let by_time = lead + ((block.time[i] - t0) / period_ms).round().max(0.0) as usize;
        let slot = match previous {
            Some(p) if by_time <= p => p + 1,
            Some(p) if by_time > p + 1 && p + 1 < video_slots => {
                let missing = by_time.min(video_slots) - p - 1;
                gaps.push(Gap {
                    at_ms: (p + 1) as f64 * period_ms,
                    duration_ms: missing as f64 * period_ms,
                    samples: missing,
                    end: false,
                });
                by_time
            }
            _ => by_time,
        };
        previous = Some(slot);
        if slot >= video_slots {
            break;
        }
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
            let s = &mut sums[clock.frame_of(slot)];
            s.0 += 1;
            s.1 += f64::from(px);
            s.2 += f64::from(py);
        }
    }
    let next = previous.map_or(0, |p| p + 1);
    if next < video_slots {
        gaps.push(Gap {
            at_ms: next as f64 * period_ms,
            duration_ms: (video_slots - next) as f64 * period_ms,
            samples: video_slots - next,
            end: true,
        });
    }
    let frames = sums
        .iter()
        .enumerate()
        .map(|(k, &(n, x, y))| {
            let expected = clock.frame_start(k + 1) - clock.frame_start(k);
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
            let (vx, vy) = r.to_video(
                x / n as f64,
                y / n as f64,
                opts.video_width,
                opts.video_height,
            );
            GazeFrame {
                x: Some(vx),
                y: Some(vy),
                valid: valid as f32,
            }
        })
        .collect();
    Placed { frames, gaps }
}

/// Samples per frame for the first `frames` frames: the split the rule above gives.
pub fn samples_per_frame(rate_hz: f64, fps: f64, frames: usize) -> Vec<usize> {
    Clock::new(rate_hz, fps).split(frames)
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

    /// The onset at sample `i` of a [`block`] at 1000 Hz (sample i at i ms).
    fn at(i: usize) -> Onset {
        Onset {
            time: i as f64,
            sample: i,
            source: "test".into(),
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
        let frames = gaze_frames(&block(1000.0, xs), &at(0), EyeChoice::Left, &opts(3600)).frames;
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
        let frames = gaze_frames(&block(1000.0, xs), &at(0), EyeChoice::Left, &opts(3)).frames;
        assert_eq!(frames[0].x, None, "13 of 33 valid is under half");
        assert_eq!(frames[1].x, Some(100.0));
        assert!((frames[1].valid - 23.0 / 33.0).abs() < 1e-6);
        assert_eq!(frames[2].x, Some(100.0));
    }

    #[test]
    fn the_onset_shifts_frame_zero_and_frames_after_the_data_are_missing() {
        let xs: Vec<f32> = (0..200).map(|i| if i < 50 { 1.0 } else { 2.0 }).collect();
        let frames = gaze_frames(&block(1000.0, xs), &at(50), EyeChoice::Left, &opts(6)).frames;
        assert_eq!(frames[0].x, Some(2.0));
        assert_eq!(frames[5].x, None, "samples end at 150 after the onset");
    }

    #[test]
    fn samples_after_a_hole_in_the_timestamps_stay_in_their_own_frames() {
        // Two seconds at 1000 Hz where sample i looks at x = its frame's number; then the
        // lines of 500 ms (samples 600..1100) are dropped from the file.
        let split = samples_per_frame(1000.0, 30.0, 60);
        let xs: Vec<f32> = split
            .iter()
            .enumerate()
            .flat_map(|(k, &n)| std::iter::repeat_n(k as f32 + 10.0, n))
            .collect();
        let mut b = block(1000.0, xs);
        let keep = |i: usize| !(600..1100).contains(&i);
        b.time = b
            .time
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .map(|(_, t)| *t)
            .collect();
        let track = b.left.as_mut().unwrap();
        for v in [&mut track.x, &mut track.y, &mut track.pupil] {
            *v = v
                .iter()
                .enumerate()
                .filter(|(i, _)| keep(*i))
                .map(|(_, x)| *x)
                .collect();
        }
        let placed = gaze_frames(&b, &at(0), EyeChoice::Left, &opts(60));
        assert_eq!(
            placed.gaps,
            vec![Gap {
                at_ms: 600.0,
                duration_ms: 500.0,
                samples: 500,
                end: false,
            }]
        );
        for (k, f) in placed.frames.iter().enumerate() {
            // Frames 18 (samples 600–632, one sample before the hole: 599) to 32 lie in
            // or touch the hole; every frame with gaze has its own number.
            match f.x {
                Some(x) => assert_eq!(x, k as f32 + 10.0, "frame {k} took another frame's samples"),
                None => assert!((18..=33).contains(&k), "frame {k} lost"),
            }
        }
        assert!(placed.frames[40].x.is_some() && placed.frames[17].x.is_some());
        assert_eq!(
            placed.frames[25].valid, 0.0,
            "inside the hole nothing was recorded"
        );
    }

    #[test]
    fn samples_lost_across_the_onset_and_at_the_end_are_gaps_not_shifts() {
        // The onset at 0 ms, but the first 100 samples are gone: sample 0 of the block is
        // stamped 100 ms. Sample at t looks at x = frame of t.
        let clock = super::super::clock::Clock::new(1000.0, 30.0);
        let xs: Vec<f32> = (100..1000)
            .map(|t| clock.frame_of(t) as f32 + 10.0)
            .collect();
        let mut b = block(1000.0, xs);
        b.time = (100..1000).map(f64::from).collect();
        let onset = Onset {
            time: 0.0,
            sample: 0,
            source: "test".into(),
        };
        let placed = gaze_frames(&b, &onset, EyeChoice::Left, &opts(40));
        assert_eq!(
            placed.gaps[0],
            Gap {
                at_ms: 0.0,
                duration_ms: 100.0,
                samples: 100,
                end: false
            }
        );
        // 40 frames are 1,333 samples; the block stops at 1000 ms.
        assert_eq!(
            placed.gaps[1],
            Gap {
                at_ms: 1000.0,
                duration_ms: 333.0,
                samples: 333,
                end: true
            }
        );
        for (k, f) in placed.frames.iter().enumerate() {
            if let Some(x) = f.x {
                assert_eq!(x, k as f32 + 10.0, "frame {k} shifted");
            }
        }
        assert!(
            placed.frames[2].x.is_none() && placed.frames[3].x.is_some(),
            "frames 0–2 (samples 0–99) lost"
        );
    }

    #[test]
    fn two_samples_on_one_millisecond_at_2_khz_take_consecutive_slots() {
        // Old 2 kHz files: each whole millisecond stamped on two samples.
        let n = 2000;
        let mut b = block(2000.0, (0..n).map(|i| (i / 67) as f32).collect());
        b.time = (0..n).map(|i| (i / 2) as f64).collect();
        let placed = gaze_frames(&b, &at(0), EyeChoice::Left, &opts(30));
        assert!(placed.gaps.is_empty(), "{:?}", placed.gaps);
        let split = samples_per_frame(2000.0, 30.0, 3);
        assert_eq!(split, [66, 67, 67]);
        assert!(
            placed.frames.iter().all(|f| f.valid == 1.0),
            "{:?}",
            placed.frames[0]
        );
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
        let frames =
            gaze_frames(&block(1000.0, vec![960.0; 40]), &at(0), EyeChoice::Left, &o).frames;
        assert_eq!(
            (frames[0].x, frames[0].y),
            (Some(320.0), Some((540.0 - 180.0) * 0.5))
        );
    }
}

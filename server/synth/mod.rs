//! The synthetic study: a faithful, documented stand-in for the paper's private data with
//! known ground truth (section 2.1 of the paper). For a seed it draws two videos' scripts
//! (animation and live action, 24 scenarios of about 5 s each), their scene documents,
//! and 12 children and 12 adults whose gaze follows [`policy`], recorded as [`eyes`]
//! would be by an EyeLink at 1000 Hz. Everything here is pure and deterministic;
//! `output` writes it to a folder and encodes the videos.

pub mod annotator;
pub mod eyes;
pub mod output;
pub mod policy;
pub mod render;
pub mod script;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::eyelink::{Block, Format, Message, Recording};
use crate::scene::{Scene, Slot};
pub use policy::{ADULTS, CHILDREN, Params};
pub use render::Style;
use script::Pose;

pub const DEFAULT_SEED: u64 = 2024;

#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub seed: u64,
    pub children: usize,
    pub adults: usize,
    pub seconds: f64,
    pub fps: f64,
    /// The size the scene documents and videos are made at (the gaze is always recorded on
    /// a 1920×1080 screen showing the video full screen).
    pub width: u32,
    pub height: u32,
    pub rate_hz: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            seed: DEFAULT_SEED,
            children: 12,
            adults: 12,
            seconds: 120.0,
            fps: 30.0,
            width: 1920,
            height: 1080,
            rate_hz: 1000.0,
        }
    }
}

/// The settings of the committed fixture (`fixtures/synth/`): the default study with its
/// scenes and videos at 640×360.
pub fn fixture_settings() -> Settings {
    Settings {
        width: 640,
        height: 360,
        ..Settings::default()
    }
}

impl Settings {
    pub fn frames(&self) -> u32 {
        (self.seconds * self.fps).round() as u32
    }
}

/// One video of the study: its style, per-frame poses and scene document.
pub struct Video {
    pub style: Style,
    pub poses: Vec<[Pose; 4]>,
    pub scene: Scene,
}

/// The generator's truth for one participant and video, per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// The attended slot, `None` for the background.
    pub slot: Vec<Option<Slot>>,
    /// Whether the frame has at least half its samples (blinks and losses excluded).
    pub valid: Vec<bool>,
}

pub struct Participant {
    /// `C01` … or `A01` …
    pub code: String,
    pub child: bool,
    pub age_years: i64,
    pub female: bool,
    pub recording: Recording,
    /// One per video, in the order of [`Study::videos`].
    pub truth: Vec<Truth>,
}

pub struct Study {
    pub settings: Settings,
    pub videos: Vec<Video>,
    pub participants: Vec<Participant>,
}

/// A sub-generator per purpose, so adding a participant does not change the videos.
fn stream(seed: u64, purpose: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(purpose);
    rng
}

pub fn videos(settings: &Settings) -> Vec<Video> {
    Style::BOTH
        .iter()
        .enumerate()
        .map(|(i, style)| {
            let mut rng = stream(settings.seed, 1 + i as u64);
            let plan = script::draw(&mut rng, settings.frames());
            let poses = script::poses(&plan, settings.frames());
            let scene = script::scene(&poses, settings.width as f32, settings.height as f32);
            Video {
                style: *style,
                poses,
                scene,
            }
        })
        .collect()
}

pub fn generate(settings: &Settings) -> Study {
    let videos = videos(settings);
    let participants = (0..settings.children + settings.adults)
        .map(|i| participant(settings, &videos, i))
        .collect();
    Study {
        settings: settings.clone(),
        videos,
        participants,
    }
}

/// The per-frame truth of a trace: the look's slot, and whether the frame has enough
/// samples to count.
fn truth(looks: &[policy::Look], trace: &eyes::Trace, settings: &Settings) -> Truth {
    let frames = settings.frames() as usize;
    let clock = crate::gaze::clock::Clock::new(settings.rate_hz, settings.fps);
    let valid = (0..frames)
        .map(|k| {
            let (a, b) = (
                trace.onset + clock.frame_start(k),
                trace.onset + clock.frame_start(k + 1),
            );
            let ok = (a..b).filter(|i| !trace.track.x[*i].is_nan()).count();
            ok * 2 >= b - a
        })
        .collect();
    Truth {
        slot: policy::per_frame(looks, frames),
        valid,
    }
}

fn participant(settings: &Settings, videos: &[Video], i: usize) -> Participant {
    let child = i < settings.children;
    let number = if child {
        i + 1
    } else {
        i - settings.children + 1
    };
    let code = format!("{}{number:02}", if child { 'C' } else { 'A' });
    let mut rng = stream(settings.seed, 100 + i as u64);
    let params = if child { &CHILDREN } else { &ADULTS };
    let age_years = if child {
        rng.random_range(7..=12)
    } else {
        rng.random_range(19..=35)
    };
    let female = rng.random_bool(0.5);
    let mean_dwell = policy::individual_dwell(&mut rng, params);
    let angle = rng.random::<f32>() * std::f32::consts::TAU;
    let reach = params.drift_px as f32 * rng.random_range(0.3..1.0f32);
    let drift_end = (reach * angle.cos(), reach * angle.sin());
    let period = 1000.0 / settings.rate_hz;
    // A session: set-up and calibration, then one block per video with a pause between.
    let mut time = 2_000_000.0 + rng.random_range(0..500_000) as f64;
    let mut messages = vec![
        Message {
            time: time - 60_000.0,
            text: "DISPLAY_COORDS 0 0 1919 1079".into(),
        },
        Message {
            time: time - 50_000.0,
            text: "RECCFG CR 1000 2 1 R".into(),
        },
        Message {
            time: time - 40_000.0,
            text: "!CAL CALIBRATION HV9 R RIGHT GOOD".into(),
        },
    ];
    let mut blocks = Vec::new();
    let mut truths = Vec::new();
    let blocks_count = videos.len();
    for (v, video) in videos.iter().enumerate() {
        let error: f64 = rng.random_range(0.2..if child { 0.7 } else { 0.45 });
        messages.push(Message {
            time: time - 20_000.0,
            text: format!(
                "!CAL VALIDATION HV9 R RIGHT GOOD ERROR {error:.2} avg. {:.2} max  OFFSET {:.2} deg. {:.1},{:.1} pix.",
                error * 2.1,
                error * 0.6,
                drift_end.0 * v as f32,
                drift_end.1 * v as f32
            ),
        });
        let looks = policy::looks(&mut rng, params, mean_dwell, &video.poses);
        let f = |share: f32| (drift_end.0 * share, drift_end.1 * share);
        let share = |b: usize| b as f32 / blocks_count as f32;
        let trace = eyes::trace(
            &mut rng,
            params,
            &looks,
            &video.poses,
            settings.rate_hz,
            settings.fps,
            (f(share(v)), f(share(v + 1))),
        );
        let n = trace.track.x.len();
        let (fixations, saccades, blinks) = eyes::events(&trace, time, settings.rate_hz);
        messages.push(Message {
            time: time + 100.0,
            text: format!("TRIALID {}", v + 1),
        });
        messages.push(Message {
            time: time + trace.onset as f64 * period,
            text: format!("VIDEO_START {}", video.style.name()),
        });
        messages.push(Message {
            time: time + (n - eyes::LEAD_MS * settings.rate_hz as usize / 1000) as f64 * period,
            text: format!("VIDEO_END {}", video.style.name()),
        });
        truths.push(truth(&looks, &trace, settings));
        blocks.push(Block {
            start: time,
            end: Some(time + (n - 1) as f64 * period),
            rate_hz: settings.rate_hz,
            href: false,
            time: (0..n).map(|i| time + i as f64 * period).collect(),
            left: None,
            right: Some(trace.track),
            fixations,
            saccades,
            blinks,
        });
        time += n as f64 * period + 30_000.0;
    }
    Participant {
        code,
        child,
        age_years,
        female,
        recording: Recording {
            format: Format::Asc,
            tracker: Some("EYELINK II CL v5.50 (EyeLink 1000 Plus)".into()),
            recorded: Some("Mon Dec  7 10:00:00 2026".into()),
            converter: Some("gazelab synth".into()),
            blocks,
            messages,
            inputs: Vec::new(),
            display_coords: Some([0.0, 0.0, 1919.0, 1079.0]),
            gaze_coords: None,
            validations: Vec::new(),
        },
        truth: truths,
    }
}

/// The L5 label of a slot (`person1` … `person4`, `box`).
pub fn l5(slot: Slot) -> String {
    crate::gaze::labels::LabelSet::L5.label(slot)
}

/// The L13 label of a slot (`person1`, `person1_right_hand`, …, `box`).
pub fn l13(slot: Slot) -> String {
    crate::gaze::labels::label_name(slot)
}

#[cfg(test)]
mod tests;

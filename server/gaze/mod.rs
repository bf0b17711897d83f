//! From eye-tracker samples to what the study is about: per-video-frame gaze, and (later)
//! labels and metrics. Pure: plain types in, plain types out.

pub mod areas;
pub mod clock;
pub mod fixations;
pub mod frames;
pub mod labels;
pub mod metrics;
pub mod sync;

pub use frames::{EyeChoice, FrameOptions, Gap, GazeFrame, Placed, Screen, gaze_frames};
pub use sync::{Onset, OnsetRule, find_onset};

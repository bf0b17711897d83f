//! Learning where people look: training sets cut from scene features and gaze labels, and
//! (next) the paper's models. Pure.

pub mod adam;
pub mod attention;
pub mod cpu;
pub mod dataset;
pub mod export;
pub mod feedforward;
pub mod lstm;
pub mod model;
pub mod network;
pub mod norm;
pub mod onnx;
pub mod similarity;
pub mod step;
pub mod train;

pub use dataset::{DatasetSpec, Samples, WINDOW};

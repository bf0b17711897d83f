//! The application layer: one module per use case, between the HTTP handlers (and the CLI)
//! and the pure domain modules (`eyelink`, `gaze`, `scene`, `learn`, `stats`, `survey`).
//! Each use case takes the store and typed inputs, loads what the domain needs, calls it and
//! returns domain types; none knows about HTTP. Handlers parse, authorise, call one of
//! these and render.
//!
//! - `import`: EyeLink files into recordings (API, upload page, `gazelab import`);
//! - `labels`: per-frame gaze labels under the study's rule and the scene's version;
//! - `metrics`: the paper's gaze metrics per recording;
//! - `compare`: group comparisons of the metrics;
//! - `datasets`: training windows, dataset sizes, the windows models are compared on.

pub mod compare;
pub mod datasets;
pub mod import;
pub mod labels;
pub mod metrics;

use crate::eyelink::ParseError;
use crate::ids::RecordingId;
use crate::stats::StatsError;
use crate::store::StoreError;
use crate::study::Invalid;

/// What a use case can answer instead of its result.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// A test that cannot be made on the groups chosen (too few, unpaired, not finite).
    #[error("{0}")]
    Stats(#[from] StatsError),
    /// An uploaded file that cannot be read.
    #[error("{0}")]
    Parse(#[from] ParseError),
    #[error("this file was already imported into the study")]
    Duplicate(Vec<RecordingId>),
}

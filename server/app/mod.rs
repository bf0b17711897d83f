//! The application layer: one module per use case, between the HTTP handlers (and the CLI)
//! and the pure domain modules (`eyelink`, `gaze`, `scene`, `learn`, `stats`, `survey`).
//! Each use case takes the store and typed inputs, loads what the domain needs, calls it and
//! returns domain types; none knows about HTTP. Handlers parse, authorise, call one of
//! these and render.
//!
//! - `import`: EyeLink files into recordings (API, upload page, `gazelab import`);
//! - `labels`: per-frame gaze labels under the study's rule and the scene's version;
//! - `metrics`: the paper's gaze metrics per recording;
//! - `areas`: interest-area reports from fixations over the scene's moving regions;
//! - `annotations`: a video's annotation sets, who may read and edit which, assignments;
//! - `agreement`: how far two annotations of a video's scene agree;
//! - `compare`: group comparisons of the metrics;
//! - `compute`: where a request's CPU-heavy part runs (blocking threads, one per core);
//! - `datasets`: training windows, dataset sizes, the windows models are compared on;
//! - `models`: a registry entry's networks, comparisons of two models;
//! - `inference`: a model's ONNX file and sessions, decisions, external models;
//! - `replay`: a model's decisions over a video beside the participants' labels;
//! - `questionnaires`: drafts checked and saved, responses imported, results, export;
//! - `training`: training runs and the paper's grid, checked, estimated and queued.

pub mod agreement;
pub mod annotations;
pub mod areas;
pub mod compare;
pub mod compute;
pub mod datasets;
pub mod import;
pub mod inference;
pub mod labels;
pub mod metrics;
pub mod models;
pub mod questionnaires;
pub mod replay;
pub mod training;

use crate::eyelink::ParseError;
use crate::ids::RecordingId;
use crate::infer::InferError;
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
    /// What is sent is already there (a questionnaire's own export imported back): what
    /// and how to add it anyway.
    #[error("{0}")]
    Conflict(String),
    /// A row the caller may see but not change (another annotator's scene).
    #[error("{0}")]
    Forbidden(&'static str),
    /// A row of the study that is not there, or is another study's.
    #[error("{0} not found")]
    NotFound(&'static str),
    /// ONNX Runtime missing, busy or refusing a model.
    #[error(transparent)]
    Infer(#[from] InferError),
    /// A failure no input explains (a worker thread that panicked, a stored file that does
    /// not read back).
    #[error("{0}")]
    Internal(String),
}

impl AppError {
    pub fn internal(err: impl std::fmt::Display) -> AppError {
        AppError::Internal(err.to_string())
    }

    /// For `map_err`: a store's "no such row" becomes "`what` not found"; any other store
    /// failure stays what it is (a database error is never reported as a missing row).
    pub fn not_found(what: &'static str) -> impl FnOnce(StoreError) -> AppError {
        move |err| match err {
            StoreError::NotFound => AppError::NotFound(what),
            other => other.into(),
        }
    }
}

pub type AppResult<T> = Result<T, AppError>;

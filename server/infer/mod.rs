//! Inference with ONNX Runtime (docs/ARCHITECTURE.md, "Inference"): the runtime library found at start
//! (or why not), a pool of sessions per registered model, and what a robot is told per
//! window (the gaze target and the head yaw to turn to). Knows nothing of HTTP or SQL.

pub mod pool;
pub mod replay;
pub mod resident;
pub mod runtime;
pub mod stream;
pub mod target;

pub use pool::Loaded;
pub use resident::{Bounds, Pools};
pub use runtime::Runtime;

/// Why a model could not be run.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// The ONNX Runtime library is missing or would not load: what to install.
    #[error("{0}")]
    Unavailable(String),
    /// The model file does not fit what gazelab sends or expects.
    #[error("{0}")]
    Model(String),
    /// The call ran past its time bound and was stopped.
    #[error("{0}")]
    TimedOut(String),
    /// The model was stopped too often and is no longer run.
    #[error("{0}")]
    Unhealthy(String),
    /// Every inference slot stayed taken for the whole time bound.
    #[error("{0}")]
    Busy(String),
    /// ONNX Runtime failed while running a model that had loaded.
    #[error("ONNX Runtime: {0}")]
    Run(String),
}

pub type InferResult<T> = Result<T, InferError>;

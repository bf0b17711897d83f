//! gazelab: a web service for eye-tracking studies of social gaze, from EyeLink files and
//! stimulus videos to gaze statistics, gaze-control models and questionnaires.
//! See `docs/ARCHITECTURE.md` for the architecture.

pub mod account;
pub mod admin;
pub mod app;
pub mod backup;
pub mod config;
pub mod demo;
pub mod eyelink;
pub mod gaze;
pub mod http;
pub mod ids;
pub mod infer;
pub mod jobs;
#[cfg(test)]
mod layers;
pub mod learn;
pub mod media;
pub mod npy;
pub mod plot;
pub mod qr;
pub mod scene;
pub mod sheet;
pub mod startup;
pub mod stats;
pub mod store;
pub mod study;
pub mod survey;
pub mod synth;

/// Logs to stderr, filtered by `RUST_LOG` (default: info for gazelab, warn for the rest).
pub fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("gazelab=info,tower_http=warn,warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

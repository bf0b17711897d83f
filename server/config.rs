//! Service configuration: defaults, then `GAZELAB_*` environment variables, then flags
//! (clap resolves the last two in that order).

use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct Config {
    /// Folder for the database and uploaded files. Each command declares its own flag for
    /// it, since `serve` and `demo` default to different folders.
    #[arg(skip)]
    pub data_dir: PathBuf,
    /// Address to listen on.
    #[arg(long, env = "GAZELAB_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Largest accepted upload, in bytes (default 4 GiB).
    #[arg(long, env = "GAZELAB_MAX_UPLOAD_BYTES", default_value_t = 4 << 30)]
    pub max_upload_bytes: u64,
    /// How much text an uploaded `.gz` EyeLink file may inflate to, in bytes (default 4 GiB,
    /// about nine times a two-hour 1000 Hz binocular session); past it the upload is refused.
    #[arg(long, env = "GAZELAB_MAX_DECOMPRESSED_BYTES", default_value_t = crate::eyelink::DEFAULT_MAX_TEXT_BYTES)]
    pub max_decompressed_bytes: u64,
    /// Mark cookies `Secure`; set when gazelab is served over https (behind a proxy).
    #[arg(long, env = "GAZELAB_SECURE_COOKIES", default_value_t = false)]
    pub secure_cookies: bool,
    /// How long a login lasts, in hours.
    #[arg(long, env = "GAZELAB_SESSION_HOURS", default_value_t = 24 * 14)]
    pub session_hours: i64,
    /// Failed logins allowed per account (and five times that per address) in 15 minutes.
    #[arg(long, env = "GAZELAB_LOGIN_ATTEMPTS", default_value_t = 5)]
    pub login_attempts: u32,
    /// A recording is flagged as poor when fewer of its frames than this share have gaze.
    #[arg(long, env = "GAZELAB_QUALITY_MIN_VALID_FRAMES", default_value_t = 0.75)]
    pub quality_min_valid_frames: f64,
    /// … or when its validation error (degrees) is above this.
    #[arg(
        long,
        env = "GAZELAB_QUALITY_MAX_VALIDATION_DEG",
        default_value_t = 1.0
    )]
    pub quality_max_validation_deg: f64,
    /// Questionnaire submissions allowed per client address and minute (0: no limit).
    #[arg(long, env = "GAZELAB_SURVEY_POSTS_PER_MINUTE", default_value_t = 600)]
    pub survey_posts_per_minute: u32,
    /// Job workers inside the server (training runs); 0 leaves jobs to `gazelab worker`.
    #[arg(long, env = "GAZELAB_WORKERS", default_value_t = 1)]
    pub workers: usize,
    /// The ONNX Runtime library (libonnxruntime.so.1.31.1) for the inference endpoints;
    /// without it, ORT_DYLIB_PATH, beside the executable, then .onnxruntime/.
    #[arg(long, env = "GAZELAB_ONNXRUNTIME")]
    pub onnxruntime: Option<PathBuf>,
}

impl Config {
    /// The same settings over another data folder.
    pub fn in_dir(mut self, data_dir: PathBuf) -> Config {
        self.data_dir = data_dir;
        self
    }

    /// Defaults for a data folder, as the flags would give them.
    pub fn for_data_dir(data_dir: PathBuf) -> Config {
        Config {
            data_dir,
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            max_upload_bytes: 4 << 30,
            max_decompressed_bytes: crate::eyelink::DEFAULT_MAX_TEXT_BYTES,
            secure_cookies: false,
            session_hours: 24 * 14,
            login_attempts: 5,
            quality_min_valid_frames: 0.75,
            quality_max_validation_deg: 1.0,
            survey_posts_per_minute: 600,
            workers: 1,
            onnxruntime: None,
        }
    }
}

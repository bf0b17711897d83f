//! Finding and loading the ONNX Runtime shared library. `ort` is built with `load-dynamic`
//! (its build-time download cannot reach the internet from a lab's machines), so the library
//! is looked for at start: the configured path, then `ORT_DYLIB_PATH`, then beside the
//! executable, then `.onnxruntime/` where `scripts/onnxruntime.sh` puts it. Without it the
//! server runs and says what to install; ort itself would panic on first use.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::{InferError, InferResult};

/// The library's file name in the `onnxruntime` wheel (which has no unversioned link).
pub const LIBRARY: &str = "libonnxruntime.so.1.31.1";

/// What to do when the library is missing.
pub const INSTALL_HINT: &str = "install ONNX Runtime 1.31 with scripts/onnxruntime.sh \
     and point ORT_DYLIB_PATH (or --onnxruntime) at the libonnxruntime.so.1.31.1 it prints";

/// The process's ONNX Runtime, or why there is none. ONNX Runtime allows one environment
/// per process and a library once loaded stays, so the first resolution holds for the
/// process (every server a test process starts shares it).
#[derive(Clone, Copy)]
pub struct Runtime(&'static Result<ort::environment::Environment, String>);

static RUNTIME: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

impl Runtime {
    /// Loads the library from the first place that has it (see the module's comment).
    pub fn load(configured: Option<&Path>) -> Runtime {
        Runtime(RUNTIME.get_or_init(|| {
            let path = candidates(configured)
                .into_iter()
                .find(|p| p.is_file())
                .ok_or_else(|| format!("ONNX Runtime is not installed: {INSTALL_HINT}"))?;
            let env = ort::init_from(&path)
                .map_err(|e| {
                    format!(
                        "ONNX Runtime at {} would not load ({e}): {INSTALL_HINT}",
                        path.display()
                    )
                })?
                .with_name("gazelab")
                .with_telemetry(false)
                .build()
                .map_err(|e| format!("ONNX Runtime at {} failed to start: {e}", path.display()))?;
            tracing::info!(library = %path.display(), "ONNX Runtime loaded");
            Ok(env)
        }))
    }

    pub fn environment(self) -> InferResult<&'static ort::environment::Environment> {
        self.0
            .as_ref()
            .map_err(|why| InferError::Unavailable(why.clone()))
    }

    pub fn available(self) -> bool {
        self.0.is_ok()
    }
}

fn candidates(configured: Option<&Path>) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = configured.map(Path::to_path_buf).into_iter().collect();
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        out.push(PathBuf::from(p));
    }
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        out.push(dir.join(LIBRARY));
    }
    out.push(Path::new(".onnxruntime").join(LIBRARY));
    out
}

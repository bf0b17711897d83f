#!/usr/bin/env bash
# The demo on a fresh machine, everything included: ONNX Runtime's library for the robots'
# inference endpoints (scripts/onnxruntime.sh), then `gazelab demo`, built in release mode,
# serving ./demo-data of the folder it is run from. Arguments go on to `gazelab demo`
# (--bind, --data-dir, …; `gazelab demo --help`). With GAZELAB_BIN set, that executable
# runs instead of a fresh build (the README's test runs the one it built).
set -euo pipefail
repo="$(cd "$(dirname "$(readlink -f "$0")")/.." && pwd)"
ORT_DYLIB_PATH="$("$repo/scripts/onnxruntime.sh")"
export ORT_DYLIB_PATH
if [ -n "${GAZELAB_BIN:-}" ]; then
    exec "$GAZELAB_BIN" demo "$@"
fi
exec cargo run --release --locked --manifest-path "$repo/Cargo.toml" -- demo "$@"

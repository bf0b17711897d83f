#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what the tests need (Debian's Chromium
# and chromedriver for the browser tests, ffmpeg for the synthetic study's encoder, ONNX
# Runtime's library for inference, an OpenAPI validator and client generator), then checks
# formatting and lints, then runs every test against the real server, a real SQLite file,
# real Chromium and the real ONNX Runtime; then the store's and the API tests again with every server's
# rows in PostgreSQL (Debian's package, a throw-away cluster on a loopback port) and an
# S3-compatible server (s3s-fs from crates.io) for the files of the bucket tests.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
[ -x /usr/bin/chromium ] || missing+=(chromium)
[ -x /usr/bin/chromedriver ] || missing+=(chromium-driver)
[ -x /usr/bin/ffmpeg ] || missing+=(ffmpeg)
if [ ${#missing[@]} -gt 0 ]; then
    echo "installing ${missing[*]} for the tests"
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo=sudo
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# ONNX Runtime's library for the inference tests (from the onnxruntime wheel, no build-time download).
ORT_DYLIB_PATH="$(scripts/onnxruntime.sh)"
export ORT_DYLIB_PATH

# openapi-spec-validator and openapi-python-client for the OpenAPI document's tests.
GAZELAB_OPENAPI_TOOLS="$(scripts/openapi-tools.sh)"
export GAZELAB_OPENAPI_TOOLS

# rustfmt and clippy come with the toolchain's default profile; add them where they are missing.
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    rustup component add rustfmt clippy
fi

cargo fmt --all -- --check
cargo clippy --locked --all-targets -- -D warnings
cargo test --locked

# The same API tests on PostgreSQL: each test's server gets a database of its own on one
# cluster, stopped and removed afterwards. An S3 server (s3s-fs) runs beside it for the
# tests of files in a bucket and the several-process test.
cluster_dir="$(mktemp)"
s3_dir="$(mktemp)"
trap 'scripts/postgres.sh stop "$(tail -1 "$cluster_dir")"; scripts/s3.sh stop "$(tail -1 "$s3_dir")"; rm -f "$cluster_dir" "$s3_dir"' EXIT
GAZELAB_TEST_POSTGRES="$(scripts/postgres.sh 2>"$cluster_dir")"
export GAZELAB_TEST_POSTGRES
s3_env="$(scripts/s3.sh 2>"$s3_dir")"
while IFS= read -r setting; do export "${setting?}"; done <<<"$s3_env"
echo "the store's and API tests again on PostgreSQL ($GAZELAB_TEST_POSTGRES) and S3 ($AWS_ENDPOINT)"
# The library's tests that open a store (the sweep, the login limiter); the rest of the
# library has no database.
cargo test --locked --lib -- store:: http::auth::
cargo test --locked --test api

#!/usr/bin/env bash
# Starts a throw-away S3-compatible server for the tests on a free loopback port and prints
# the environment that points gazelab at it (AWS_ENDPOINT=… lines). `scripts/s3.sh stop DIR`
# stops it and removes its files. The server is s3s-fs (crates.io: a real S3 implementation
# over a folder), built once into .s3s-fs/; its compiled dependencies stay in the cargo target
# folder for the next run.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "${1:-}" = stop ]; then
    dir="$2"
    [ -f "$dir/pid" ] && kill "$(cat "$dir/pid")" 2>/dev/null || true
    rm -rf "$dir"
    exit 0
fi

version=0.14.1
bin=.s3s-fs/bin/s3s-fs
if [ ! -x "$bin" ] || [ "$(cat .s3s-fs/version 2>/dev/null)" != "$version" ]; then
    echo "building s3s-fs $version for the tests" >&2
    cargo install --quiet --locked s3s-fs --version "$version" --features binary --root .s3s-fs \
        --target-dir "${CARGO_TARGET_DIR:-/var/tmp/gazelab-target}/s3s-fs" >&2
    echo "$version" >.s3s-fs/version
fi

dir="$(mktemp -d /tmp/gazelab-s3.XXXXXX)"
mkdir -p "$dir/root/gazelab"
port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
"$bin" --host 127.0.0.1 --port "$port" --access-key gazelab --secret-key gazelab-secret \
    "$dir/root" >"$dir/server.log" 2>&1 &
echo $! >"$dir/pid"
for _ in $(seq 100); do
    if python3 -c "import socket; socket.create_connection(('127.0.0.1', $port), 0.2)" 2>/dev/null; then
        break
    fi
    sleep 0.1
done
cat <<ENV
AWS_ENDPOINT=http://127.0.0.1:$port
AWS_ALLOW_HTTP=true
AWS_ACCESS_KEY_ID=gazelab
AWS_SECRET_ACCESS_KEY=gazelab-secret
AWS_REGION=us-east-1
GAZELAB_TEST_S3=s3://gazelab
ENV
echo "$dir" >&2

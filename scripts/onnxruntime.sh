#!/usr/bin/env bash
# Installs ONNX Runtime's shared library, which the inference endpoints load at run time
# (docs/ARCHITECTURE.md, "Inference"): the library of the `onnxruntime` PyPI wheel, the one download
# source reachable from the lab's machines. Prints the library's path, for ORT_DYLIB_PATH.
#   scripts/onnxruntime.sh [folder]      (default: .onnxruntime in the repository)
set -euo pipefail
cd "$(dirname "$0")/.."
version=1.31.1
dir="${1:-.onnxruntime}"
lib="$dir/libonnxruntime.so.$version"
if [ ! -f "$lib" ]; then
    if ! python3 -m pip --version >/dev/null 2>&1; then
        sudo=""
        [ "$(id -u)" -eq 0 ] || sudo=sudo
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends python3-pip >&2
    fi
    wheels="$(mktemp -d)"
    trap 'rm -rf "$wheels"' EXIT
    # The wheel's library does not depend on the Python it is built for: ask for one
    # fixed build so any local Python can fetch it.
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
        --python-version 3.11 --platform manylinux_2_28_x86_64 \
        "onnxruntime==$version" -d "$wheels" >&2
    mkdir -p "$dir"
    python3 - "$wheels"/onnxruntime-*.whl "$dir" <<'PY'
import shutil, sys, zipfile
from pathlib import Path

wheel, target = sys.argv[1], Path(sys.argv[2])
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith("onnxruntime/capi/libonnxruntime.so"):
            with z.open(name) as src, open(target / Path(name).name, "wb") as dst:
                shutil.copyfileobj(src, dst)
PY
fi
realpath "$lib"

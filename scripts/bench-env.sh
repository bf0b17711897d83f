#!/usr/bin/env bash
# The training benchmark's alternatives, each on the CPU in a virtual environment of its own,
# used by `cargo bench --bench train` only (the tests never need them):
#   scripts/bench-env.sh torch   PyTorch in /var/tmp/gazelab-torch (GAZELAB_TORCH_VENV). PyPI's
#                                Linux x86-64 wheel is the CUDA build (about 5 GB with NVIDIA's
#                                libraries); it runs on the CPU where there is no GPU, and the
#                                benchmark hides any GPU from it.
#   scripts/bench-env.sh keras   TensorFlow-CPU and Keras in /var/tmp/gazelab-keras
#                                (GAZELAB_KERAS_VENV).
set -euo pipefail
case "${1:-}" in
    torch)
        venv="${GAZELAB_TORCH_VENV:-/var/tmp/gazelab-torch}"
        packages=("torch==2.15.0")
        check='import torch; print("PyTorch", torch.__version__, "threads", torch.get_num_threads())'
        ;;
    keras)
        venv="${GAZELAB_KERAS_VENV:-/var/tmp/gazelab-keras}"
        packages=("tensorflow-cpu==2.22.0")
        check='import tensorflow as tf, keras; print("TensorFlow", tf.__version__, "Keras", keras.__version__)'
        ;;
    *)
        echo "usage: $0 torch|keras" >&2
        exit 2
        ;;
esac
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q "${packages[@]}" "numpy>=2"
"$venv/bin/python" -c "$check"

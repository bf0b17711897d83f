#!/usr/bin/env bash
# The training benchmark's second alternative: PyTorch on the CPU in a virtual environment of
# its own, used by `cargo bench --bench train` only (the tests never need it). PyPI's Linux
# x86-64 wheel is the CUDA build (about 5 GB with NVIDIA's libraries); it runs on the CPU
# where there is no GPU, and the benchmark hides any GPU from it.
set -euo pipefail
venv="${GAZELAB_TORCH_VENV:-/var/tmp/gazelab-torch}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q "torch==2.15.0" "numpy>=2"
"$venv/bin/python" -c 'import torch; print("PyTorch", torch.__version__, "threads", torch.get_num_threads())'

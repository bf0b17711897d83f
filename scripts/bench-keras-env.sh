#!/usr/bin/env bash
# The training benchmark's alternative: TensorFlow/Keras on the CPU in a virtual environment
# of its own, used by `cargo bench --bench train` only (the tests never need it).
set -euo pipefail
venv="${GAZELAB_KERAS_VENV:-/var/tmp/gazelab-keras}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q "tensorflow-cpu==2.22.0" "numpy>=2"
"$venv/bin/python" -c 'import tensorflow as tf, keras; print("TensorFlow", tf.__version__, "Keras", keras.__version__)'

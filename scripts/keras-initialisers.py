"""Reference figures of Keras's initialisers for the paper's two models.

Builds both models with the layers of `benches/keras_train.py` (Keras 3 in the benchmark's
environment, `scripts/bench-env.sh keras`) for 20 seeds and prints, per trainable weight
(in the model's order), its shape and the figures of a fresh draw: the largest |w| over the
seeds, the mean standard deviation, and for the LSTM's recurrent kernels the mean largest
|W·Wᵀ − I| over the whole kernel and over its gate blocks. `learn::model`'s tests hold
these numbers.

  /var/tmp/gazelab-keras/bin/python scripts/keras-initialisers.py
"""
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benches"))
import numpy as np  # noqa: E402
import keras  # noqa: E402
import keras_train  # noqa: E402

SEEDS = 20


def gram_off(w):
    return float(np.abs(w @ w.T - np.eye(len(w))).max())


out = {"keras": keras.__version__}
for kind in ["lstm", "transformer"]:
    figures = []
    for seed in range(SEEDS):
        keras.utils.set_random_seed(seed)
        model = keras_train.build_model(kind, 5)
        for i, w in enumerate(model.trainable_weights):
            v = np.asarray(w.numpy(), dtype=np.float64)
            if seed == 0:
                figures.append({"name": w.path.split("/", 1)[1] if "/" in w.path else w.path,
                                "layer": w.path.split("/")[0], "shape": list(v.shape),
                                "max_abs": 0.0, "sd": 0.0})
            f = figures[i]
            f["max_abs"] = max(f["max_abs"], float(np.abs(v).max()))
            f["sd"] += float(v.std()) / SEEDS
            if "recurrent" in w.path:
                units = v.shape[0]
                blocks = [v[:, g * units:(g + 1) * units] for g in range(4)]
                f["gram_off"] = f.get("gram_off", 0.0) + gram_off(v) / SEEDS
                f["block_gram_off"] = f.get("block_gram_off", 0.0) + max(
                    gram_off(b) for b in blocks) / SEEDS
    out[kind] = figures
print(json.dumps(out, indent=1))

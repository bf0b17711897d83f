"""The alternative in the training benchmark: the paper's two models in TensorFlow/Keras.

Reads a dataset export (x.npy or X.npy: float32 n x 30 x 28 raw scene features; y.npy:
class indices; groups.npy: participant codes) and prints one JSON object on the last line
of stdout. Run by benches/train.rs on the same export as the Rust models.

  keras_train.py throughput DIR --labels 5 --model lstm|transformer --batch 20 [--threads 1]
  keras_train.py cv DIR --labels 5 --model lstm|transformer [--epochs 10] [--step 1]
                 [--folds 6] [--seed 1]
"""
import argparse
import json
import math
import os
import resource
import sys
import time

# One CPU thread unless --threads says more, as the Rust side, and set before TensorFlow is
# imported: the thread pools are sized at import and the config calls below only hold if
# nothing ran yet.
THREADS = 1
if "--threads" in sys.argv[:-1]:
    THREADS = int(sys.argv[sys.argv.index("--threads") + 1])
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
os.environ["CUDA_VISIBLE_DEVICES"] = ""
os.environ["TF_NUM_INTRAOP_THREADS"] = str(THREADS)
os.environ["TF_NUM_INTEROP_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = str(THREADS)

import numpy as np  # noqa: E402
import tensorflow as tf  # noqa: E402

tf.config.threading.set_intra_op_parallelism_threads(THREADS)
tf.config.threading.set_inter_op_parallelism_threads(1)
# A fresh model per fold retraces its functions by design; the warning about it is noise.
tf.get_logger().setLevel("ERROR")

import keras  # noqa: E402
from keras import layers, ops  # noqa: E402

WINDOW, FEATURES = 30, 28

# Keras's own counts for the paper's models: a different count means a different model.
PARAMETERS = {
    ("lstm", 5): 57_157,
    ("lstm", 13): 57_677,
    ("transformer", 5): 65_961,
    ("transformer", 13): 66_193,
}


class PositionEmbedding(layers.Layer):
    """Adds a learned vector per time step, so attention can tell the steps apart."""

    def __init__(self, length, width, **kwargs):
        super().__init__(**kwargs)
        self.length = length
        self.embedding = layers.Embedding(length, width)

    def build(self, input_shape):
        self.embedding.build((self.length,))

    def call(self, x):
        return x + self.embedding(ops.arange(self.length))


def build_model(kind, labels):
    inputs = keras.Input((WINDOW, FEATURES))
    if kind == "lstm":
        x = layers.LSTM(64, activation="tanh", return_sequences=True)(inputs)
        x = layers.LSTM(64)(x)
    else:
        x = PositionEmbedding(WINDOW, FEATURES)(inputs)
        h = layers.LayerNormalization(epsilon=1e-6)(x)
        x = x + layers.MultiHeadAttention(num_heads=2, key_dim=FEATURES)(h, h)
        h = layers.LayerNormalization(epsilon=1e-6)(x)
        h = layers.Dense(1024, activation="swish")(h)
        x = x + layers.Dense(FEATURES)(h)
        x = layers.GlobalMaxPooling1D()(x)
    outputs = layers.Dense(labels, activation="softmax")(x)
    model = keras.Model(inputs, outputs)
    expected = PARAMETERS.get((kind, labels))
    assert expected is None or model.count_params() == expected, (
        f"{kind} with {labels} labels has {model.count_params()} parameters, not {expected}"
    )
    model.compile(
        optimizer=keras.optimizers.Adam(learning_rate=1e-3, epsilon=1e-7),
        loss="sparse_categorical_crossentropy",
        metrics=["accuracy"],
    )
    return model


def load(directory, labels):
    name = "x.npy" if os.path.exists(os.path.join(directory, "x.npy")) else "X.npy"
    x = np.load(os.path.join(directory, name)).astype(np.float32, copy=False)
    y = np.load(os.path.join(directory, "y.npy")).astype(np.int64)
    # The Rust export writes NumPy unicode; other writers leave objects or bytes.
    raw = np.load(os.path.join(directory, "groups.npy"), allow_pickle=True)
    groups = np.array([g.decode() if isinstance(g, bytes) else str(g) for g in raw.tolist()])
    if x.ndim != 3 or x.shape[1:] != (WINDOW, FEATURES):
        sys.exit(f"{name} is {x.shape}, not n x {WINDOW} x {FEATURES}")
    if not len(x) == len(y) == len(groups):
        sys.exit(f"{len(x)} windows, {len(y)} labels and {len(groups)} participant codes")
    if len(y) and (y.min() < 0 or y.max() >= labels):
        sys.exit(f"labels run from {y.min()} to {y.max()}; --labels is {labels}")
    return x, y, groups


def standardise(x, rows):
    """Per-feature mean and population SD of the rows' windows over all steps; SD 0 is 1."""
    flat = x[rows].reshape(-1, FEATURES).astype(np.float64)
    mean, sd = flat.mean(axis=0), flat.std(axis=0)
    sd[sd <= 1e-9] = 1.0
    return ((x - mean) / sd).astype(np.float32)


def top_k(probabilities, y, k):
    best = np.argsort(-probabilities, axis=1, kind="stable")[:, :k]
    return float((best == y[:, None]).any(axis=1).mean())


def throughput(args):
    x, y, groups = load(args.dir, args.labels)
    people = np.unique(groups)
    train = ~np.isin(groups, people[::6])
    xs, ys = standardise(x, np.arange(len(x)))[train], y[train]
    model = build_model(args.model, args.labels)
    # Tracing costs seconds: warm up on ten full batches plus one as short as the epoch's
    # last, so the timed epoch runs already-traced functions only.
    warm = min(len(xs), 10 * args.batch + len(xs) % args.batch)
    model.fit(xs[:warm], ys[:warm], batch_size=args.batch, epochs=1, shuffle=False, verbose=0)
    started = time.perf_counter()
    model.fit(xs, ys, batch_size=args.batch, epochs=1, shuffle=True, verbose=0)
    seconds = time.perf_counter() - started
    return {
        "mode": "throughput",
        "model": args.model,
        "batch": args.batch,
        "threads": THREADS,
        "windows": int(len(xs)),
        "seconds": seconds,
        "windows_per_second": len(xs) / seconds,
        "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "parameters": model.count_params(),
        "tensorflow": tf.__version__,
    }


def cross_validate(args):
    x, y, groups = load(args.dir, args.labels)
    # Subsample by start frame where the export has one (as the Rust side), else by index.
    start_path = os.path.join(args.dir, "start.npy")
    start = np.load(start_path) if os.path.exists(start_path) else np.arange(len(x))
    kept = np.flatnonzero(start % args.step == 0)
    x, y, groups = x[kept], y[kept], groups[kept]
    rng = np.random.default_rng(args.seed)
    people = np.unique(groups)
    if len(people) < args.folds:
        sys.exit(f"{args.folds} folds need {args.folds} participants; there are {len(people)}")
    rng.shuffle(people)
    fold_of = {p: j % args.folds for j, p in enumerate(people)}
    fold = np.array([fold_of[g] for g in groups])
    started = time.perf_counter()
    folds, parameters = [], None
    for f in range(args.folds):
        others = np.array(sorted(p for p in people if fold_of[p] != f))
        rng.shuffle(others)
        # Round half away from zero, as Rust's f64::round.
        held = min(max(math.floor(len(others) * 0.15 + 0.5), 1), len(others) - 1)
        validation = (fold != f) & np.isin(groups, others[:held])
        train = (fold != f) & ~validation
        test = fold == f
        xs = standardise(x, np.flatnonzero(train))
        keras.utils.set_random_seed(args.seed + f)
        model = build_model(args.model, args.labels)
        parameters = model.count_params()
        stop = keras.callbacks.EarlyStopping(
            monitor="val_accuracy", patience=10, restore_best_weights=True, mode="max"
        )
        history = model.fit(
            xs[train],
            y[train],
            validation_data=(xs[validation], y[validation]),
            batch_size=20,
            epochs=args.epochs,
            shuffle=True,
            callbacks=[stop],
            verbose=0,
        )
        probabilities = model.predict(xs[test], batch_size=256, verbose=0)
        folds.append(
            {
                "top": [top_k(probabilities, y[test], k) for k in (1, 2, 3)],
                "epochs": len(history.history["loss"]),
            }
        )
        keras.backend.clear_session()
    tops = np.array([fold["top"] for fold in folds])
    return {
        "mode": "cv",
        "model": args.model,
        "folds": folds,
        "top_mean": tops.mean(axis=0).tolist(),
        "top_sd": tops.std(axis=0, ddof=1).tolist(),
        "windows": int(len(kept)),
        "seconds": time.perf_counter() - started,
        "parameters": parameters,
        "tensorflow": tf.__version__,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    modes = parser.add_subparsers(dest="mode", required=True)
    for name in ("throughput", "cv"):
        mode = modes.add_parser(name)
        mode.add_argument("dir")
        mode.add_argument("--labels", type=int, required=True)
        mode.add_argument("--model", choices=("lstm", "transformer"), required=True)
    modes.choices["throughput"].add_argument("--batch", type=int, default=20)
    modes.choices["throughput"].add_argument("--threads", type=int, default=1)
    cv = modes.choices["cv"]
    cv.add_argument("--epochs", type=int, default=10)
    cv.add_argument("--step", type=int, default=1)
    cv.add_argument("--folds", type=int, default=6)
    cv.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    if min(getattr(args, "batch", 1), getattr(args, "epochs", 1), getattr(args, "step", 1)) < 1:
        parser.error("--batch, --epochs and --step must be at least 1")
    if getattr(args, "threads", 1) < 1:
        parser.error("--threads must be at least 1")
    if args.mode == "cv" and args.folds < 2:
        parser.error("--folds must be at least 2")
    report = throughput(args) if args.mode == "throughput" else cross_validate(args)
    print(json.dumps(report), flush=True)


if __name__ == "__main__":
    main()

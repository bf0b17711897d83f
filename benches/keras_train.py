"""The alternative in the training benchmark: the paper's two models in TensorFlow/Keras.

Reads a dataset export (x.npy or X.npy: float32 n x 30 x 28 raw scene features; y.npy:
class indices; groups.npy: participant codes) and prints one JSON object on the last line
of stdout. Run by benches/train.rs on the same export as the Rust models.

  keras_train.py throughput DIR --labels 5 --model lstm|transformer --batch 20 [--threads 1]
  keras_train.py cv DIR --labels 5 --model lstm|transformer [--epochs 10] [--step 1]
                 [--folds 6] [--seed 1]
"""
import os
import resource
import sys
import time

# One CPU thread unless --threads says more, as the Rust side, and set before TensorFlow is
# imported: the thread pools are sized at import and the config calls below only hold if
# nothing ran yet.
THREADS = int(sys.argv[sys.argv.index("--threads") + 1]) if "--threads" in sys.argv[:-1] else 1
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
os.environ["CUDA_VISIBLE_DEVICES"] = ""
os.environ["TF_NUM_INTRAOP_THREADS"] = str(THREADS)
os.environ["TF_NUM_INTEROP_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = str(THREADS)

from train_protocol import FEATURES, PARAMETERS, WINDOW, folds, run, summary  # noqa: E402
from train_protocol import throughput_data, top_k  # noqa: E402
import tensorflow as tf  # noqa: E402

tf.config.threading.set_intra_op_parallelism_threads(THREADS)
tf.config.threading.set_inter_op_parallelism_threads(1)
# A fresh model per fold retraces its functions by design; the warning about it is noise.
tf.get_logger().setLevel("ERROR")

import keras  # noqa: E402
from keras import layers, ops  # noqa: E402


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


def throughput(args):
    xs, ys = throughput_data(args)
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
    started = time.perf_counter()
    done, parameters, windows = [], None, 0
    for f, xs, y, train, validation, test in folds(args):
        windows = len(y)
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
        done.append(
            {
                "top": [top_k(probabilities, y[test], k) for k in (1, 2, 3)],
                "epochs": len(history.history["loss"]),
            }
        )
        keras.backend.clear_session()
    return {
        "mode": "cv",
        "model": args.model,
        **summary(done),
        "windows": windows,
        "seconds": time.perf_counter() - started,
        "parameters": parameters,
        "tensorflow": tf.__version__,
    }


if __name__ == "__main__":
    run(__doc__, throughput, cross_validate)

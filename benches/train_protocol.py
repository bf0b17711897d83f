"""What the training benchmark's alternatives share: the export's loading, the
standardisation, the folds and held-out participants, top-k accuracy and the command line.

Imported by benches/keras_train.py and benches/torch_train.py, each of which builds and
trains its library's models under this one protocol (the Rust side's, in
server/learn/train.rs).
"""
import argparse
import json
import math
import os
import sys

import numpy as np

WINDOW, FEATURES = 30, 28

# Keras's counts for the paper's models (trainable parameters): a different count means a
# different model.
PARAMETERS = {
    ("lstm", 5): 57_157,
    ("lstm", 13): 57_677,
    ("transformer", 5): 65_961,
    ("transformer", 13): 66_193,
}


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


def throughput_data(args):
    """The throughput's windows: the first fold's training participants (every sixth
    participant left out), standardised over the whole export."""
    x, y, groups = load(args.dir, args.labels)
    people = np.unique(groups)
    train = ~np.isin(groups, people[::6])
    return standardise(x, np.arange(len(x)))[train], y[train]


def folds(args):
    """Yields, per fold, its index, the kept windows' labels and standardised features, and
    the masks of its training, held-out validation and test windows."""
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
    for f in range(args.folds):
        others = np.array(sorted(p for p in people if fold_of[p] != f))
        rng.shuffle(others)
        # Round half away from zero, as Rust's f64::round.
        held = min(max(math.floor(len(others) * 0.15 + 0.5), 1), len(others) - 1)
        validation = (fold != f) & np.isin(groups, others[:held])
        train = (fold != f) & ~validation
        xs = standardise(x, np.flatnonzero(train))
        yield f, xs, y, train, validation, fold == f


def summary(folds_done):
    tops = np.array([fold["top"] for fold in folds_done])
    return {
        "folds": folds_done,
        "top_mean": tops.mean(axis=0).tolist(),
        "top_sd": tops.std(axis=0, ddof=1).tolist(),
    }


def arguments(description):
    parser = argparse.ArgumentParser(description=description)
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
    return args


def run(doc, throughput, cross_validate):
    """A script's command line: its mode's report as one JSON object on stdout."""
    args = arguments(doc.split("\n")[0])
    report = throughput(args) if args.mode == "throughput" else cross_validate(args)
    print(json.dumps(report), flush=True)

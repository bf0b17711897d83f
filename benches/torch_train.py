"""The second alternative in the training benchmark: the paper's two models in PyTorch.

The same architectures, initialisers, optimiser and protocol as benches/keras_train.py
(whose parameter counts it asserts), on the same export, on the CPU. Prints one JSON object
on the last line of stdout. Run by benches/train.rs.

  torch_train.py throughput DIR --labels 5 --model lstm|transformer --batch 20 [--threads 1]
  torch_train.py cv DIR --labels 5 --model lstm|transformer [--epochs 10] [--step 1]
                 [--folds 6] [--seed 1]
"""
import os
import resource
import sys
import time

# The thread pools are sized when torch is imported: set them from the command line first.
_threads = sys.argv[sys.argv.index("--threads") + 1] if "--threads" in sys.argv[:-1] else "1"
os.environ["OMP_NUM_THREADS"] = _threads
os.environ["MKL_NUM_THREADS"] = _threads
os.environ["CUDA_VISIBLE_DEVICES"] = ""

from train_protocol import FEATURES, PARAMETERS, WINDOW, folds, run, summary  # noqa: E402
from train_protocol import throughput_data, top_k  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402
from torch.nn import functional as F  # noqa: E402

torch.set_num_threads(int(_threads))
torch.set_num_interop_threads(1)


def glorot(linear):
    nn.init.xavier_uniform_(linear.weight)
    nn.init.zeros_(linear.bias)
    return linear


class Lstm(nn.Module):
    """Two LSTM(64) layers, the last step's output into the softmax layer.

    PyTorch's LSTM adds two bias vectors where Keras has one: the second is held at zero
    and not trained, so the trainable parameters are Keras's. Keras's initialisers: Glorot
    uniform input kernels, orthogonal recurrent kernels, zero biases but the forget gate's 1
    (both libraries order the gates input, forget, cell, output).
    """

    def __init__(self, labels):
        super().__init__()
        self.lstm = nn.LSTM(FEATURES, 64, num_layers=2, batch_first=True)
        for layer in range(2):
            ih = getattr(self.lstm, f"weight_ih_l{layer}")
            hh = getattr(self.lstm, f"weight_hh_l{layer}")
            # Keras's Glorot on its (inputs, 256) kernel has the same bounds on PyTorch's
            # transposed (256, inputs).
            nn.init.xavier_uniform_(ih)
            # Keras's orthogonal initialiser on the (64, 256) kernel, transposed into
            # PyTorch's (256, 64).
            kernel = torch.empty(64, 256)
            nn.init.orthogonal_(kernel)
            hh.data.copy_(kernel.T)
            bias = getattr(self.lstm, f"bias_ih_l{layer}")
            nn.init.zeros_(bias)
            bias.data[64:128] = 1.0
            second = getattr(self.lstm, f"bias_hh_l{layer}")
            nn.init.zeros_(second)
            second.requires_grad_(False)
        self.out = glorot(nn.Linear(64, labels))

    def forward(self, x):
        h, _ = self.lstm(x)
        return self.out(h[:, -1])


class Transformer(nn.Module):
    """Position embedding, one pre-norm encoder block (2 heads of width 28, a 1,024-wide
    swish feed-forward layer), global max pooling, the softmax layer: Keras's layers one by
    one, attention written out because PyTorch's own splits the width between the heads."""

    def __init__(self, labels):
        super().__init__()
        self.position = nn.Parameter(torch.empty(WINDOW, FEATURES).uniform_(-0.05, 0.05))
        self.norm1 = nn.LayerNorm(FEATURES, eps=1e-6)
        self.heads, self.key = 2, FEATURES
        width = self.heads * self.key
        self.q = glorot(nn.Linear(FEATURES, width))
        self.k = glorot(nn.Linear(FEATURES, width))
        self.v = glorot(nn.Linear(FEATURES, width))
        self.o = glorot(nn.Linear(width, FEATURES))
        self.norm2 = nn.LayerNorm(FEATURES, eps=1e-6)
        self.up = glorot(nn.Linear(FEATURES, 1024))
        self.down = glorot(nn.Linear(1024, FEATURES))
        self.out = glorot(nn.Linear(FEATURES, labels))

    def forward(self, x):
        n = x.shape[0]
        x = x + self.position
        h = self.norm1(x)

        def split(t):
            return t.view(n, WINDOW, self.heads, self.key).transpose(1, 2)

        a = F.scaled_dot_product_attention(split(self.q(h)), split(self.k(h)), split(self.v(h)))
        x = x + self.o(a.transpose(1, 2).reshape(n, WINDOW, self.heads * self.key))
        h = self.norm2(x)
        x = x + self.down(F.silu(self.up(h)))
        return self.out(x.amax(dim=1))


def build_model(kind, labels):
    model = Lstm(labels) if kind == "lstm" else Transformer(labels)
    count = sum(p.numel() for p in model.parameters() if p.requires_grad)
    expected = PARAMETERS.get((kind, labels))
    assert expected is None or count == expected, (
        f"{kind} with {labels} labels has {count} parameters, not {expected}"
    )
    trainable = [p for p in model.parameters() if p.requires_grad]
    return model, torch.optim.Adam(trainable, lr=1e-3, eps=1e-7), count


def epoch(model, optimiser, xs, ys, batch, generator):
    """One shuffled pass of Adam steps over the windows."""
    model.train()
    for rows in torch.randperm(len(xs), generator=generator).split(batch):
        optimiser.zero_grad(set_to_none=True)
        loss = F.cross_entropy(model(xs[rows]), ys[rows])
        loss.backward()
        optimiser.step()


@torch.no_grad()
def predict(model, xs):
    model.eval()
    return torch.cat([F.softmax(model(b), dim=1) for b in xs.split(256)]).numpy()


def throughput(args):
    xs, ys = (torch.from_numpy(a) for a in throughput_data(args))
    torch.manual_seed(1)
    model, optimiser, count = build_model(args.model, args.labels)
    generator = torch.Generator().manual_seed(1)
    # Warm up the allocator and the kernels' first calls, as the Keras side traces first.
    warm = min(len(xs), 10 * args.batch)
    epoch(model, optimiser, xs[:warm], ys[:warm], args.batch, generator)
    started = time.perf_counter()
    epoch(model, optimiser, xs, ys, args.batch, generator)
    seconds = time.perf_counter() - started
    return {
        "mode": "throughput",
        "model": args.model,
        "batch": args.batch,
        "threads": torch.get_num_threads(),
        "windows": int(len(xs)),
        "seconds": seconds,
        "windows_per_second": len(xs) / seconds,
        "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "parameters": count,
        "torch": torch.__version__,
    }


def cross_validate(args):
    started = time.perf_counter()
    done, parameters, windows = [], None, 0
    for f, x, y, train, validation, test in folds(args):
        windows = len(y)
        xs = torch.from_numpy(x)
        torch.manual_seed(args.seed + f)
        generator = torch.Generator().manual_seed(args.seed + f)
        model, optimiser, parameters = build_model(args.model, args.labels)
        # Early stopping on the held-out participants' accuracy, patience 10, the best
        # epoch's weights restored: Keras's EarlyStopping as the Keras script sets it.
        best, best_state, best_epoch, epochs = -1.0, None, 0, 0
        for e in range(1, args.epochs + 1):
            epochs = e
            epoch(model, optimiser, xs[train], torch.from_numpy(y[train]), 20, generator)
            accuracy = top_k(predict(model, xs[validation]), y[validation], 1)
            if accuracy > best:
                best, best_epoch = accuracy, e
                best_state = {k: v.clone() for k, v in model.state_dict().items()}
            if e - best_epoch >= 10:
                break
        model.load_state_dict(best_state)
        probabilities = predict(model, xs[test])
        done.append(
            {"top": [top_k(probabilities, y[test], k) for k in (1, 2, 3)], "epochs": epochs}
        )
    return {
        "mode": "cv",
        "model": args.model,
        **summary(done),
        "windows": windows,
        "seconds": time.perf_counter() - started,
        "parameters": parameters,
        "torch": torch.__version__,
    }


if __name__ == "__main__":
    run(__doc__, throughput, cross_validate)

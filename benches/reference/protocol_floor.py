"""The arithmetic floor of the paper-preset protocol (issue 14's 1 h target).

Counts the floating-point operations of every trial the protocol runs (the
configurations of a journal, the split sizes of the data set, D's and G's layer
shapes, the steps of `train_trial`), measures this machine's single-precision matrix
product peak with PyTorch/MKL (large square products, 1 and 2 threads, best of 10),
and prints the protocol's time if every flop ran at that peak. Run by hand:

    python3 benches/reference/protocol_floor.py models/eval/trials.jsonl out/paper

The count is of the matrix products only (2 flops per multiply-add); Adam, the
activations, the losses and E's retraining for the unseen areas come on top.
"""
import argparse
import json
import time
from collections import Counter

HIDDEN = {1: [100, 200], 2: [100, 200, 400], 3: [100, 200, 400, 1000],
          4: [100, 200, 400, 1000, 1000], 5: [100, 200, 600, 400, 1000, 600, 1000]}
# D's inputs in models/eval (the shipped pipeline): the language heads' 34 and 8
# values, x_v's 200 and the map's 12, the rule's 28 for I+C+V only.
DIMS = {"I": 34, "I+C": 34 + 8, "V": 200 + 12, "I+C+V": 34 + 8 + 200 + 12 + 28}
CLASSES = 4
BATCH = 50
Z = 100  # G's noise
G_HIDDEN = [100, 100, 100, 100]


def d_layers(dim, structure, source):
    widths = [dim] + HIDDEN[structure]
    layers = list(zip(widths[:-1], widths[1:]))
    heads = CLASSES + (1 if source else 0)
    return layers + [(widths[-1], heads)]


def madds(layers):
    return sum(a * b for a, b in layers)


def trial_flops(method, inputs, structure, n_train, n_eval, epochs):
    dim = DIMS[inputs]
    adversarial = method != "baseline"
    d = d_layers(dim, structure, adversarial)
    fwd = madds(d)                      # per sample
    first = d[0][0] * d[0][1]
    wgrad = fwd                         # the weights' gradients
    dx = fwd - first                    # back to the first layer's output
    g_in = Z + (CLASSES if method == "cgan" else 0)
    gw = [g_in] + G_HIDDEN + [dim]
    g = madds(list(zip(gw[:-1], gw[1:])))
    steps = [BATCH] * (n_train // BATCH) + ([n_train % BATCH] if n_train % BATCH >= 2 else [])
    per_epoch = 0
    for n in steps:
        if adversarial:
            # D's step: G samples n fakes, D forward and back on [real; fake] (2n).
            per_epoch += n * g + 2 * n * (fwd + wgrad + dx)
            # G's step: n fresh fakes, D forward and back to its input (every layer),
            # G's weight gradients and its own backward.
            per_epoch += n * g + n * (fwd + dx + first) + 2 * n * g
        else:
            per_epoch += n * (fwd + wgrad + dx)
    per_epoch += n_eval * fwd           # validation and test every epoch
    return 2 * per_epoch * epochs


def peak(threads):
    import torch
    torch.set_num_threads(threads)
    a = torch.randn(2000, 2000)
    b = torch.randn(2000, 2000)
    for _ in range(3):
        a @ b
    best = 1e9
    for _ in range(10):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2 * 2000 ** 3 / best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("journal")
    ap.add_argument("data", help="the data set directory (its samples.jsonl gives the splits)")
    ap.add_argument("--epochs", type=int, default=100)
    a = ap.parse_args()
    split = {"standard": Counter(), "unseen-areas": Counter()}
    for line in open(f"{a.data}/samples.jsonl"):
        r = json.loads(line)
        split["standard"][r["split"]] += 1
        split["unseen-areas"][r["split_unseen_areas"]] += 1
    configs = Counter()
    for line in open(a.journal):
        r = json.loads(line)
        if "trial" not in r:
            continue
        t = r["trial"]
        configs[(r["splitting"], t["method"], t["inputs"], t["structure"])] += 1
    total = 0.0
    for (splitting, method, inputs, structure), n in sorted(configs.items()):
        s = split[splitting]
        f = trial_flops(method, inputs, structure, s["train"], s["valid"] + s["test"], a.epochs)
        total += n * f
        print(f"{splitting:13s} {method:8s} {inputs:6s} ({structure}) x{n}: {f / 1e12:.3f} TFLOP per trial")
    print(f"{sum(configs.values())} trials: {total / 1e12:.1f} TFLOP of matrix products")
    p1, p2 = peak(1), peak(2)
    print(f"PyTorch/MKL sgemm peak, 2000^3: {p1 / 1e9:.1f} GFLOP/s on one thread, {p2 / 1e9:.1f} on two")
    print(f"at that peak: {total / (2 * p1) / 60:.1f} min with two trials side by side, "
          f"{total / p2 / 60:.1f} min with one trial on both threads")


if __name__ == "__main__":
    main()

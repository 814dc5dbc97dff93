"""Two protocol journals (trials.jsonl of `mmcgan eval`) side by side: per configuration
the number of trials, converged ones, and the mean +- sd of validation and test
accuracy over the converged trials, with Welch's t statistic of the test means.

    python3 benches/reference/compare_journals.py A/trials.jsonl B/trials.jsonl

Used to check that D and G on the plain kernel (model::kernel, train::plain) give the candle loop's results in
distribution (the same seeds give nearby, not identical, floats).
"""

import json
import statistics
import sys


def load(path):
    out = {}
    for line in open(path):
        d = json.loads(line)
        t = d.get("trial")
        if not t:
            continue
        key = (d["splitting"], t["method"], t["inputs"], t["structure"])
        out.setdefault(key, []).append(t)
    return out


def stats(ts):
    ok = [t for t in ts if t["failure"] is None]
    if not ok:
        return len(ts), 0, None, None, None, None
    v = [100 * t["valid_acc"] for t in ok]
    te = [100 * t["test_acc"] for t in ok]
    sd = lambda x: statistics.stdev(x) if len(x) > 1 else 0.0
    return len(ts), len(ok), statistics.mean(v), sd(v), statistics.mean(te), sd(te)


def main():
    a, b = load(sys.argv[1]), load(sys.argv[2])
    print(f"{'configuration':44} {'A: n ok valid test':34} {'B: n ok valid test':34} t(test)")
    for key in sorted(set(a) | set(b)):
        sa, sb = stats(a.get(key, [])), stats(b.get(key, []))
        cell = lambda s: (
            f"{s[0]:2d} {s[1]:2d} {s[2]:5.1f}+-{s[3]:3.1f} {s[4]:5.1f}+-{s[5]:3.1f}"
            if s[2] is not None
            else f"{s[0]:2d} {s[1]:2d} (none converged)"
        )
        t = ""
        if sa[1] > 1 and sb[1] > 1:
            se = (sa[5] ** 2 / sa[1] + sb[5] ** 2 / sb[1]) ** 0.5
            t = f"{(sa[4] - sb[4]) / se:+.2f}" if se > 0 else ""
        name = " ".join(str(k) for k in key)
        print(f"{name:44} {cell(sa):34} {cell(sb):34} {t}")


main()

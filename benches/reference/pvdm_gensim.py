"""Reference for `mmcgan pvdm check`: the same self-retrieval check and inference
timing with gensim's Doc2Vec (PV-DM, mean, negative sampling) on the same corpus and
settings. Run by hand, not in CI:

    pip install gensim
    mmcgan dataset corpus --out /tmp/c20k.txt --sentences 20000 --seed 7
    python3 benches/reference/pvdm_gensim.py /tmp/c20k.txt --dim 100 --probes 500
    mmcgan pvdm check --corpus /tmp/c20k.txt --dim 100 --probes 500

Tokens follow the crate's rule (lower case, letters/digits/inner apostrophes).
"""
import argparse
import json
import re
import time

import numpy as np
from gensim.models.doc2vec import Doc2Vec, TaggedDocument

TOKEN = re.compile(r"[0-9a-z]+(?:'[0-9a-z]+)*")


def tokens(line):
    return TOKEN.findall(line.lower())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("corpus")
    ap.add_argument("--dim", type=int, default=200)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--min-count", type=int, default=5)
    ap.add_argument("--probes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    lines = [l for l in open(a.corpus, encoding="utf-8").read().splitlines() if l.strip()]
    docs = [TaggedDocument(tokens(l), [i]) for i, l in enumerate(lines)]
    t0 = time.perf_counter()
    m = Doc2Vec(docs, dm=1, dm_mean=1, vector_size=a.dim, window=5, negative=5, hs=0,
                min_count=a.min_count, sample=1e-3, epochs=a.epochs, alpha=0.025,
                min_alpha=0.0001, workers=1, seed=a.seed)
    train_s = time.perf_counter() - t0
    dv = m.dv.vectors / np.linalg.norm(m.dv.vectors, axis=1, keepdims=True)
    top1 = top10 = 0
    infer_s = 0.0
    probes = min(a.probes, len(docs))
    for i in range(probes):
        t = time.perf_counter()
        v = m.infer_vector(docs[i].words, epochs=a.epochs)
        infer_s += time.perf_counter() - t
        sims = dv @ (v / (np.linalg.norm(v) or 1.0))
        better = int((sims > sims[i]).sum())
        top1 += better == 0
        top10 += better < 10
    print(json.dumps({
        "sentences": len(docs), "probes": probes, "self_top1": round(top1 / probes, 4),
        "self_top10": round(top10 / probes, 4), "train_s": round(train_s, 3),
        "infer_ms_per_sentence": round(1000 * infer_s / probes, 4), "gensim": __import__("gensim").__version__,
    }))


if __name__ == "__main__":
    main()

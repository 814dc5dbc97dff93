"""Is the label recoverable from the inputs alone? A check of a generated data set, run
by hand (not in CI): simple features of exactly what a model will see (pooled depth
with its validity, the three metadata values, bags of words of the two sentences) and
an off-the-shelf classifier, trained on the train split, selected on nothing, reported
on valid and test, beside the ceiling the label noise allows (label vs label_clean).

    pip install numpy pillow scikit-learn
    mmcgan dataset synth --out /tmp/learn6k --samples 6000 --seed 2
    python3 benches/reference/learnability.py /tmp/learn6k
"""
import json
import sys

import numpy as np
from PIL import Image
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.feature_extraction.text import CountVectorizer


def depth_features(path, by=24, bx=32):
    d = np.asarray(Image.open(path), dtype=np.float32) / 1000.0
    h, w = d.shape
    blocks = d[: h // by * by, : w // bx * bx].reshape(by, h // by, bx, w // bx)
    valid = (blocks > 0).mean(axis=(1, 3))
    s = np.where(blocks > 0, blocks, 0).sum(axis=(1, 3))
    n = (blocks > 0).sum(axis=(1, 3))
    mean = np.where(n > 0, s / np.maximum(n, 1), 0)
    return np.concatenate([mean.ravel(), valid.ravel()])


def main(root):
    recs = [json.loads(l) for l in open(f"{root}/samples.jsonl")]
    y = np.array([int(r["label"][1]) - 1 for r in recs])
    clean = np.array([int(r["label_clean"][1]) - 1 for r in recs])
    split = np.array([r["split"] for r in recs])
    meta = np.array([[r["camera_height_m"], r["target_height_m"], r["camera_tilt_rad"]] for r in recs])
    depth = np.stack([depth_features(f"{root}/{r['depth']}") for r in recs])
    tr = split == "train"
    vi = CountVectorizer(binary=True).fit([r["instruction"] for r, t in zip(recs, tr) if t])
    vc = CountVectorizer(binary=True).fit([r["context"] for r, t in zip(recs, tr) if t])
    text = np.hstack([vi.transform([r["instruction"] for r in recs]).toarray(),
                      vc.transform([r["context"] for r in recs]).toarray()])
    inst = vi.transform([r["instruction"] for r in recs]).toarray()
    # The ceiling with perfect features: the rule's own inputs as recorded (what an
    # ideal E and PV-DM would carry), so only the label noise is left to miss.
    kinds = ["table", "drawer", "desk", "shelf"]
    onehot = lambda k: [float(k == x) for x in kinds]
    facts = np.array([
        [r["facts"]["space_ratio"], r["facts"]["area_visible_fraction"], r["target_height_m"],
         r["facts"]["reach_depth_m"],
         (r["facts"]["clearance_m"] if r["facts"]["clearance_m"] is not None else 9.0)
         - r["facts"]["object_size_m"][2]]
        + onehot(r["furniture"]) + onehot(r["facts"]["instruction_furniture"])
        + onehot(r["facts"]["context_furniture"])
        + [float(r["facts"]["context_type"] == t) for t in ("holding", "on_furniture", "elsewhere")]
        for r in recs])
    sets = {"I (instruction only)": inst, "I+C (text only)": text,
            "V (depth + metadata)": np.hstack([depth, meta]),
            "the rule's true facts (ceiling)": facts,
            "I+C+V": np.hstack([text, depth, meta])}
    out = {"samples": len(recs), "noise_ceiling_test": float((y == clean)[split == "test"].mean())}
    for name, x in sets.items():
        clf = HistGradientBoostingClassifier(max_iter=300, learning_rate=0.1, random_state=0)
        clf.fit(x[tr], y[tr])
        out[name] = {s: round(float((clf.predict(x[split == s]) == y[split == s]).mean()), 4)
                     for s in ("valid", "test")}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(sys.argv[1])

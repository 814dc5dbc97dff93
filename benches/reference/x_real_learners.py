"""Where does the shipped pipeline lose the answer? Learners on x_real and on facts.

Reads what `mmcgan probe --features-out PATH` writes (PATH.f32, PATH.json: rows
[x_inst, x_c, x_v] of every sample, labels, splits). Every learner is fitted on the
training split only and scored on validation and test (4-class; binarised A1+A2
against A3+A4):
  - logistic regression, gradient boosting and an MLP on x_real (D's own accuracy
    is in the model's manifest);
  - with --sizes, gradient boosting on growing shares of the training split;
  - with --data DIR (the data set's samples.jsonl), gradient boosting where a block
    is replaced by the rule's recorded facts: true language facts + x_v,
    x_inst + x_c + true vision facts, both true, and x_v with the true free square
    added, which says which block loses what;
  - with --plane CSV (`mmcgan geometric --plane-features-out CSV`), the true language
    facts with the map-free plane features, the metadata and the true kind in view:
    the most an image-only model could make of free space as measured there.

  - with --data, the language heads of `train --language-heads` (logistic
    regressions on the raw sentence vectors, fitted on train) in place of the sentence
    blocks, and with --map CSV (`mmcgan geometric --map-features-out CSV`) the map
    features of `train --map-features` beside x_v.

  - with --data of a data set that records `free_square_in_view_m`, the true facts
    with the free square replaced by what a noise-free frame shows of it (bounds
    with unseen cells occupied and free): the ceiling of any model reading the image.

    python3 benches/reference/x_real_learners.py /tmp/feat [--sizes] [--data DIR] [--plane CSV] [--map CSV]
"""

import argparse
import json

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor
from sklearn.linear_model import LogisticRegression
from sklearn.neural_network import MLPClassifier
from sklearn.preprocessing import StandardScaler

KIND = {None: -1, "table": 0, "drawer": 1, "desk": 2, "shelf": 3}
CONTEXT = {"holding": 0, "on_furniture": 1, "elsewhere": 2}


def load(path):
    meta = json.load(open(path + ".json"))
    x = np.fromfile(path + ".f32", dtype="<f4").reshape(meta["rows"], meta["columns"])
    idx = {k: np.array(meta[k]) for k in ("train", "valid", "test")}
    # `mmcgan probe --features-out` writes the raw blocks (PV-DM's vectors and E's x_v)
    # whatever the model's D takes; older files have no layout entry.
    layout = meta.get("layout", [meta["columns"] // 3] * 3)
    if layout[0] != meta["block"] or layout[1] != meta["block"]:
        raise SystemExit(f"{path}: sentence blocks of {layout[:2]}, not raw {meta['block']}-d vectors")
    return x, np.array(meta["labels"]), idx, meta["ids"], layout


def language_facts(r):
    f = r["facts"]
    return [
        KIND[f["instruction_furniture"]],
        1 if f["instruction_type"] == "I_Y" else 0,
        CONTEXT[f["context_type"]],
        KIND[f["context_furniture"]],
        *f["object_size_m"],
    ]


def vision_facts(r):
    """kind, target height, free square, share visible, clearance, reach depth,
    camera height, camera tilt."""
    f = r["facts"]
    clearance = f["clearance_m"] if f["clearance_m"] is not None else 9.0
    return [
        KIND[r["furniture"]],
        r["target_height_m"],
        f["free_square_m"],
        f["area_visible_fraction"],
        min(clearance, 9.0),
        f["reach_depth_m"],
        r["camera_height_m"],
        r["camera_tilt_rad"],
    ]


def report(name, model, x, y, idx):
    model.fit(x[idx["train"]], y[idx["train"]])
    line = f"{name:48s}"
    for split in ("valid", "test"):
        p = model.predict(x[idx[split]])
        t = y[idx[split]]
        line += f" {split} {100 * np.mean(p == t):5.1f} % (bin {100 * np.mean((p < 2) == (t < 2)):5.1f})"
    print(line, flush=True)


def gbm():
    return HistGradientBoostingClassifier(random_state=1, max_iter=300)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("features")
    ap.add_argument("--sizes", action="store_true")
    ap.add_argument("--data")
    ap.add_argument("--plane")
    ap.add_argument("--map")
    a = ap.parse_args()
    if (a.plane or a.map) and not a.data:
        ap.error("--plane and --map need --data (the true facts and the records)")
    x, y, idx, ids, layout = load(a.features)
    xs = StandardScaler().fit(x[idx["train"]]).transform(x)
    i_end, c_end = layout[0], layout[0] + layout[1]
    print(f"{a.features}: {len(idx['train'])} train, {len(idx['valid'])} valid, {len(idx['test'])} test")
    report("x_real, logistic regression", LogisticRegression(max_iter=2000, C=0.1), xs, y, idx)
    report("x_real, gradient boosting", gbm(), xs, y, idx)
    report(
        "x_real, MLP 256-128",
        MLPClassifier((256, 128), alpha=1e-3, early_stopping=True, random_state=1, max_iter=300),
        xs, y, idx,
    )
    if a.sizes:
        train = np.random.default_rng(1).permutation(idx["train"])
        for share in (0.25, 0.5, 0.75, 1.0):
            part = dict(idx, train=train[: int(share * len(train))])
            report(f"x_real, gradient boosting, {len(part['train'])} train", gbm(), xs, y, part)
    if a.data:
        recs = {}
        for line in open(f"{a.data}/samples.jsonl"):
            r = json.loads(line)
            recs[r["id"]] = r
        rows = [recs[i] for i in ids]
        lang = np.array([language_facts(r) for r in rows])
        vis = np.array([vision_facts(r) for r in rows])
        xl, xc, xv = xs[:, :i_end], xs[:, i_end:c_end], xs[:, c_end:]
        report("true language facts + x_v", gbm(), np.hstack([lang, xv]), y, idx)
        report("x_inst + x_c + true vision facts", gbm(), np.hstack([xl, xc, vis]), y, idx)
        report("true language + true vision facts", gbm(), np.hstack([lang, vis]), y, idx)
        report("true language facts + x_v + true free square", gbm(), np.hstack([lang, xv, vis[:, [2]]]), y, idx)
        if all(r["facts"].get("free_square_in_view_m") for r in rows):
            # The ceiling of any model that reads the image: the true facts, but the
            # free square only as a noise-free frame bounds it (`dataset synth` records
            # it with unseen cells counted occupied, and free).
            bounds = np.array([r["facts"]["free_square_in_view_m"] for r in rows])
            in_view = np.hstack([lang, np.delete(vis, 2, axis=1), bounds])
            report("true facts, free square as the frame shows it", gbm(), in_view, y, idx)
        if a.plane:
            p = read_csv(a.plane, ids)
            # How well the features measure the free square, with the kind in view.
            xk = np.hstack([p, vis[:, [0]]])
            reg = HistGradientBoostingRegressor(random_state=1).fit(xk[idx["train"]], vis[idx["train"], 2])
            t = vis[idx["test"], 2]
            e = reg.predict(xk[idx["test"]]) - t
            print(
                f"free square from plane features + kind (regression, test): R^2 {1 - np.mean(e**2) / np.var(t):.3f},"
                f" mean absolute error {100 * np.mean(np.abs(e)):.1f} cm"
            )
            report(
                "true language + plane features + metadata + kind",
                gbm(),
                np.hstack([lang, p, vis[:, [0, 1, 6, 7]]]),
                y,
                idx,
            )
        # What `train --language-heads` does: linear heads on the raw sentence vectors,
        # fitted on train, their probabilities (and the object's expected size) as D's
        # sentence block.
        heads = language_heads(x, layout, rows, idx)
        xv_raw = xs[:, c_end : c_end + 200]  # E's x_v without map features
        report("language heads + x_v", gbm(), np.hstack([heads, xv_raw]), y, idx)
        report("language heads + x_inst + x_c + x_v", gbm(), np.hstack([heads, xs]), y, idx)
        report("language heads + true vision facts", gbm(), np.hstack([heads, vis]), y, idx)
        if a.map:
            # `mmcgan geometric --map-features-out CSV`: the map entry and the free space
            # inside the area's extent.
            mp = read_csv(a.map, ids)
            report("language heads + x_v + map features", gbm(), np.hstack([heads, xv_raw, mp]), y, idx)
            report("true language + x_v + map features", gbm(), np.hstack([lang, xv_raw, mp]), y, idx)



def read_csv(path, ids):
    """Rows of `mmcgan geometric --plane-features-out / --map-features-out` (id, then
    values), in the order of `ids`."""
    rows = {}
    for line in open(path):
        cells = line.strip().split(",")
        rows[cells[0]] = [float(v) for v in cells[1:]]
    return np.array([rows[i] for i in ids])


def language_heads(x, layout, rows, idx):
    """Logistic-regression heads on the raw PV-DM vectors (the first 200 values of each
    sentence block), fitted on the training split."""
    dim = 200
    xi, xc = x[:, :dim], x[:, layout[0] : layout[0] + dim]
    tr = idx["train"]
    objects = sorted({r["facts"]["object"] for r in rows})
    size = {r["facts"]["object"]: r["facts"]["object_size_m"] for r in rows}
    targets = [
        (xi, [KIND[r["facts"]["instruction_furniture"]] + 1 for r in rows]),
        (xi, [1 if r["facts"]["instruction_type"] == "I_Y" else 0 for r in rows]),
        (xi, [objects.index(r["facts"]["object"]) for r in rows]),
        (xc, [CONTEXT[r["facts"]["context_type"]] for r in rows]),
        (xc, [KIND[r["facts"]["context_furniture"]] + 1 for r in rows]),
    ]
    out = []
    for block, t in targets:
        t = np.array(t)
        sc = StandardScaler().fit(block[tr])
        m = LogisticRegression(max_iter=2000).fit(sc.transform(block[tr]), t[tr])
        out.append(m.predict_proba(sc.transform(block)))
        if len(out) == 3:
            # Only the objects seen in training have a column.
            sizes = np.array([size[objects[k]] for k in m.classes_])
    out.append(out[2] @ sizes)
    return np.hstack(out)


if __name__ == "__main__":
    main()

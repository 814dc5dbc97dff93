"""A live capture in PyTorch with the shipped extractor's weights, for comparison
with the node's (run by hand, not in CI):

    pip install torch safetensors pillow
    cargo build --release
    python3 benches/reference/capture_torch.py [models/extractor.safetensors] [config/observations/desk-3-left.png]

The timed part is what the node does with a 16UC1 message: bytes -> metres (0 = no
data) -> the same 4x4 block preprocessing (mean normalised depth of the valid pixels
and the valid share) -> E -> x_v and E's class probabilities. The weights are ours
(channels-last convolutions mapped to PyTorch's layout); E's probabilities are
checked against `mmcgan predict` on the same frame. 2 threads, median of 300.
"""

import json
import statistics
import subprocess
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from safetensors.numpy import load_file

torch.set_num_threads(2)
weights = sys.argv[1] if len(sys.argv) > 1 else "models/extractor.safetensors"
png = sys.argv[2] if len(sys.argv) > 2 else "config/observations/desk-3-left.png"
Z_NEAR, Z_FAR, POOL = 0.45, 4.0, 4
META = [1.142363, 0.74, -0.515294]

w = {k: torch.from_numpy(v.copy()) for k, v in load_file(weights).items()}


def conv_weight(m, c_in):
    # Ours: (4 c_in, c_out), rows in (dy, dx, c) order; PyTorch: (c_out, c_in, 2, 2).
    c_out = m.shape[1]
    return m.reshape(2, 2, c_in, c_out).permute(3, 2, 0, 1).contiguous()


conv = [(conv_weight(w[f"conv{i}.weight"], c), w[f"conv{i}.bias"]) for i, c in [(1, 2), (2, 16), (3, 32)]]


def extractor(planes, meta):
    x = planes.permute(0, 3, 1, 2)  # NHWC -> NCHW
    for cw, cb in conv:
        x = F.relu(F.conv2d(x, cw, cb, stride=2))
    x = F.max_pool2d(x, 2).permute(0, 2, 3, 1).flatten(1)  # flatten in our (h, w, c) order
    x = F.relu(x @ w["fc4.weight"] + w["fc4.bias"])
    x = torch.cat([x, meta], 1) @ w["fc5.weight"] + w["fc5.bias"]
    x = (x - w["bn5.running_mean"]) / torch.sqrt(w["bn5.running_var"] + 1e-5) * w["bn5.weight"] + w["bn5.bias"]
    f = F.relu(F.relu(x) @ w["fc6.weight"] + w["fc6.bias"])
    return F.softmax(f @ w["out.weight"] + w["out.bias"], 1), f


def capture(raw, meta):
    mm = torch.from_numpy(np.frombuffer(raw, dtype="<u2").reshape(480, 640).astype(np.float32))
    valid = mm > 0
    z = ((mm / 1000.0 - Z_NEAR) / (Z_FAR - Z_NEAR)).clamp(0, 1) * valid
    # (120, 4, 160, 4) blocks
    s = z.reshape(120, POOL, 160, POOL).sum((1, 3))
    n = valid.reshape(120, POOL, 160, POOL).sum((1, 3)).float()
    depth = torch.where(n > 0, s / n.clamp(min=1), torch.zeros(()))
    planes = torch.stack([depth, n / (POOL * POOL)], -1).unsqueeze(0)
    return extractor(planes, meta)


raw = np.asarray(Image.open(png), dtype=np.uint16).astype("<u2").tobytes()
meta = torch.tensor([META], dtype=torch.float32)
with torch.no_grad():
    probs, f = capture(raw, meta)
    ts = []
    for _ in range(300):
        t = time.perf_counter()
        capture(raw, meta)
        ts.append(time.perf_counter() - t)
ts.sort()
print(f"capture in PyTorch {torch.__version__} (bytes -> x_v): median {1000 * statistics.median(ts):.3f} ms, "
      f"p99 {1000 * ts[int(0.99 * (len(ts) - 1))]:.3f} ms")
with torch.no_grad():
    planes = torch.rand(1, 120, 160, 2)
    extractor(planes, meta)
    ts = []
    for _ in range(300):
        t = time.perf_counter()
        extractor(planes, meta)
        ts.append(time.perf_counter() - t)
print(f"  of which E forward alone: median {1000 * statistics.median(ts):.3f} ms")

ours = json.loads(subprocess.run(
    ["target/release/mmcgan", "predict", "--depth", png, "--camera-height", str(META[0]),
     "--target-height", str(META[1]), "--camera-angle", str(META[2]),
     "--instruction", "Put the cup on the table."],
    check=True, capture_output=True, text=True).stdout)["extractor_probabilities"]
diff = max(abs(a - b) for a, b in zip(ours, probs[0].tolist()))
print(f"E's probabilities: ours {[round(p, 5) for p in ours]}, PyTorch {[round(p, 5) for p in probs[0].tolist()]}, "
      f"max difference {diff:.2e}")
assert diff < 1e-4, "the two extractors disagree"

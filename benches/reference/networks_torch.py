"""The shapes of benches/model.rs in PyTorch, for comparison (run by hand, not in CI):

    pip install torch && python3 benches/reference/networks_torch.py

Same layers as src/model/extractor.rs (three 2x2 stride-2 convolutions on 2x120x160,
a 2x2 pool, FC 256, metadata joined into FC 256 + BN, FC 200, FC 4) and src/train/reference/gan.rs
(D structure (4) with two heads, G 4x100 BN + tanh), channels-last where ours is.
Times are medians over repeats, 2 threads.
"""

import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(2)
torch.manual_seed(1)


class Extractor(nn.Module):
    def __init__(self):
        super().__init__()
        self.c1 = nn.Conv2d(2, 16, 2, stride=2)
        self.c2 = nn.Conv2d(16, 32, 2, stride=2)
        self.c3 = nn.Conv2d(32, 64, 2, stride=2)
        self.fc4 = nn.Linear(64 * 7 * 10, 256)
        self.fc5 = nn.Linear(256 + 3, 256)
        self.bn5 = nn.BatchNorm1d(256)
        self.fc6 = nn.Linear(256, 200)
        self.out = nn.Linear(200, 4)

    def forward(self, x, meta):
        x = F.dropout(F.relu(self.c1(x)), 0.2, self.training)
        x = F.relu(self.c2(x))
        x = F.relu(self.c3(x))
        x = F.max_pool2d(x, 2).flatten(1)
        x = F.relu(self.fc4(x))
        x = F.relu(self.bn5(self.fc5(torch.cat([x, meta], 1))))
        f = F.relu(self.fc6(x))
        return self.out(f), f


def mlp(sizes):
    layers = []
    for a, b in zip(sizes, sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


class D(nn.Module):
    def __init__(self):
        super().__init__()
        self.trunk = mlp([600, 100, 200, 400, 1000, 1000])
        self.source = nn.Linear(1000, 1)
        self.cls = nn.Linear(1000, 4)

    def forward(self, x):
        h = self.trunk(x)
        return self.source(h), self.cls(h)


class G(nn.Module):
    def __init__(self):
        super().__init__()
        layers, w = [], 104
        for _ in range(4):
            layers += [nn.Linear(w, 100), nn.BatchNorm1d(100), nn.ReLU()]
            w = 100
        self.net = nn.Sequential(*layers, nn.Linear(100, 600), nn.Tanh())

    def forward(self, z):
        return self.net(z)


def bench(name, f, repeats=20):
    f()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    print(f"{name}: {1000 * statistics.median(ts):.2f} ms")


e = Extractor()
x1, m1 = torch.rand(1, 2, 120, 160), torch.ones(1, 3)
x64, m64, y64 = torch.rand(64, 2, 120, 160), torch.ones(64, 3), torch.ones(64, dtype=torch.long)
e.eval()
with torch.no_grad():
    bench("extractor_forward_1", lambda: e(x1, m1))
e.train()
opt = torch.optim.Adam(e.parameters(), 5e-4)


def e_step():
    opt.zero_grad()
    F.cross_entropy(e(x64, m64)[0], y64).backward()
    opt.step()


bench("extractor_train_step_64", e_step, 10)
d, g = D(), G()
areas = torch.rand(37, 600)
with torch.no_grad():
    bench("discriminator4_37_areas", lambda: F.softmax(d(areas)[1], 1))
od = torch.optim.Adam(d.parameters(), 5e-5, betas=(0.5, 0.9))
og = torch.optim.Adam(g.parameters(), 5e-5, betas=(0.5, 0.9))
data, labels = torch.randn(1070, 600), torch.arange(1070) % 4


def epoch():
    perm = torch.randperm(1070)
    for i in range(0, 1070, 50):
        idx = perm[i : i + 50]
        if len(idx) < 2:
            continue
        x, y = data[idx], labels[idx]
        z = torch.cat([torch.randn(len(idx), 100), F.one_hot(y, 4).float()], 1)
        fake = g(z).detach()
        s_r, c_r = d(x)
        s_f, _ = d(fake)
        j_s = 0.5 * (F.binary_cross_entropy_with_logits(s_r, torch.ones_like(s_r))
                     + F.binary_cross_entropy_with_logits(s_f, torch.zeros_like(s_f)))
        od.zero_grad()
        (j_s + 0.2 * F.cross_entropy(c_r, y)).backward()
        od.step()
        z = torch.cat([torch.randn(len(idx), 100), F.one_hot(y, 4).float()], 1)
        s_f, _ = d(g(z))
        og.zero_grad()
        (-0.5 * F.binary_cross_entropy_with_logits(s_f, torch.zeros_like(s_f))).backward()
        og.step()


bench("cgan4_epoch_22_steps", epoch, 5)

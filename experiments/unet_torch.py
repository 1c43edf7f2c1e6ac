#!/usr/bin/env python3
"""PyTorch peer of the energymap U-Net: the same architecture (two 3x3 conv + batch norm + ReLU
per level, 2x2 max pooling, 2x2 transposed convolutions, concatenated skips, 1x1 head with two
outputs), timed for training (forward + backward + Adam step) and inference on the CPU.

  pip install torch && python3 experiments/unet_torch.py [width ...]

Writes target/criterion/unet_torch.json (or the path in UNET_TORCH_OUT). `cargo xtask bench`
runs it and then the burn figures in one run, and writes the table side by side.
"""
import json
import os
import sys
import time

import torch
from torch import nn

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def double(i, o):
    return nn.Sequential(
        nn.Conv2d(i, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True),
        nn.Conv2d(o, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True))


class UNet(nn.Module):
    def __init__(self, base=16, depth=4):
        super().__init__()
        self.enc = nn.ModuleList([double(4 if l == 0 else base << (l - 1), base << l)
                                  for l in range(depth + 1)])
        self.ups = nn.ModuleList([nn.ConvTranspose2d(base << (l + 1), base << l, 2, stride=2)
                                  for l in reversed(range(depth))])
        self.dec = nn.ModuleList([double(2 * (base << l), base << l) for l in reversed(range(depth))])
        self.head = nn.Conv2d(base, 2, 1)
        self.pool = nn.MaxPool2d(2)

    def forward(self, x):
        skips = []
        for i, e in enumerate(self.enc):
            if i > 0:
                x = self.pool(x)
            x = e(x)
            skips.append(x)
        x = skips.pop()
        for up, dec in zip(self.ups, self.dec):
            x = dec(torch.cat([up(x), skips.pop()], 1))
        return self.head(x)


def measure(width, batch=4, size=256, steps=3, make=None, outputs=2):
    """Training (forward, backward, Adam) and inference images/s of `make(width)` (this
    file's U-Net by default) with `outputs` output channels."""
    torch.manual_seed(0)
    net = (make or UNet)(width)
    params = sum(p.numel() for p in net.parameters())
    x = torch.randn(batch, 4, size, size)
    y = torch.randn(batch, outputs, size, size)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    net.train()
    for i in range(steps + 1):
        if i == 1:
            t = time.perf_counter()
        opt.zero_grad()
        loss = ((net(x) - y) ** 2).mean()
        loss.backward()
        opt.step()
    train = steps * batch / (time.perf_counter() - t)
    net.eval()
    with torch.no_grad():
        net(x)
        t = time.perf_counter()
        for _ in range(steps):
            net(x)
        infer = steps * batch / (time.perf_counter() - t)
    return {"width": width, "params": params, "batch": batch, "size": size,
            "train_images_per_s": train, "infer_images_per_s": infer}


if __name__ == "__main__":
    torch.set_num_threads(int(os.environ.get("THREADS", os.cpu_count() or 2)))
    widths = [int(a) for a in sys.argv[1:]] or [16, 32]
    rows = [measure(w) for w in widths]
    for r in rows:
        print(f"PyTorch {torch.__version__}, {torch.get_num_threads()} threads, width {r['width']} "
              f"({r['params']} params): train {r['train_images_per_s']:.3f} images/s, "
              f"infer {r['infer_images_per_s']:.3f} images/s")
    out = os.environ.get("UNET_TORCH_OUT") or os.path.join(ROOT, "target/criterion/unet_torch.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        json.dump({"torch": torch.__version__, "threads": torch.get_num_threads(), "rows": rows}, f,
                  indent=1)

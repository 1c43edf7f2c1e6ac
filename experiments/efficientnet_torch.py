#!/usr/bin/env python3
"""PyTorch reference for energymap's EfficientNet-Lite0: the companion package's own model
(efficientnet_lite_pytorch, lukemelas' architecture) on the same pinned checkpoint that
`energymap weights fetch` converts.

  pip install torch scikit-image efficientnet-lite-pytorch
  python3 experiments/efficientnet_torch.py reference PTH
  python3 experiments/efficientnet_torch.py bench [width ...]

`reference` writes crates/model/tests/data/imagenet/*.png (fixed test images from
scikit-image's CC0 / public-domain samples, centre-cropped and resized to 224 px) and
crates/model/tests/data/efficientnet_lite0_logits.json: PyTorch's 1000 logits for each,
computed from the PNGs as stored (the test reads the same pixels), in eval mode, input
(pixel - 127) / 128 as the TensorFlow Lite builder normalises.
"""
import json
import os
import sys

import numpy as np
import torch
from PIL import Image

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "crates", "model", "tests", "data")
SIZE = 224
IMAGES = ["chelsea", "coffee", "rocket", "astronaut"]


def lite0(pth):
    from efficientnet_lite_pytorch import EfficientNet
    model = EfficientNet.from_pretrained("efficientnet-lite0", weights_path=pth)
    return model.eval()


def fixed_image(name):
    import skimage.data
    img = Image.fromarray(getattr(skimage.data, name)()).convert("RGB")
    w, h = img.size
    side = min(w, h)
    box = ((w - side) // 2, (h - side) // 2, (w - side) // 2 + side, (h - side) // 2 + side)
    return img.crop(box).resize((SIZE, SIZE), Image.BILINEAR)


def normalised(img):
    x = np.asarray(img, dtype=np.float32)
    x = (x - 127.0) / 128.0
    return torch.from_numpy(x.transpose(2, 0, 1).copy()).unsqueeze(0)


def reference(pth):
    torch.manual_seed(0)
    model = lite0(pth)
    out = os.path.join(DATA, "imagenet")
    os.makedirs(out, exist_ok=True)
    cases = []
    for name in IMAGES:
        path = os.path.join(out, f"{name}.png")
        fixed_image(name).save(path)
        img = Image.open(path).convert("RGB")
        with torch.no_grad():
            logits = model(normalised(img))[0].double().numpy()
        top5 = [int(i) for i in np.argsort(-logits)[:5]]
        print(f"{name}: top-5 {top5}")
        cases.append({"image": f"imagenet/{name}.png", "top5": top5,
                      "logits": [float(v) for v in logits]})
    doc = {
        "made_by": "python3 experiments/efficientnet_torch.py reference",
        "torch": torch.__version__,
        "model": "efficientnet_lite_pytorch.EfficientNet.from_pretrained('efficientnet-lite0'), eval()",
        "input": "RGB PNG pixels p in 0-255, (p - 127) / 128, NCHW",
        "cases": cases,
    }
    with open(os.path.join(DATA, "efficientnet_lite0_logits.json"), "w") as f:
        json.dump(doc, f)
        f.write("\n")


# `bench`: the energymap U-Net over EfficientNet-Lite0 (crates/model/src/unet.rs), early
# fusion: the pretrained stem takes 4 channels, a full-resolution double convolution gives the
# finest skip, decoder widths (w, 2w, 3w, 4w, 8w) with 2x2 transposed convolutions, and a 1x1
# head; timed like experiments/unet_torch.py (batch 4, 256 px, forward + backward + Adam).
LEVEL_ENDS = [0, 2, 4, 10, 15]


def double(i, o):
    from torch import nn
    return nn.Sequential(
        nn.Conv2d(i, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True),
        nn.Conv2d(o, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True))


def lite_unet(width):
    from torch import nn
    from efficientnet_lite_pytorch import EfficientNet

    class LiteUNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.backbone = EfficientNet.from_name("efficientnet-lite0", in_channels=4)
            # The classifier's head convolution and linear layer are not part of the encoder.
            self.backbone._conv_head = self.backbone._bn1 = self.backbone._fc = None
            self.full = double(4, width)
            skips = [width, 16, 24, 40, 112, 320]
            widths = [width, 2 * width, 3 * width, 4 * width, 8 * width]
            self.ups, self.dec = nn.ModuleList(), nn.ModuleList()
            for level in reversed(range(5)):
                below = skips[5] if level == 4 else widths[level + 1]
                self.ups.append(nn.ConvTranspose2d(below, widths[level], 2, stride=2))
                self.dec.append(double(widths[level] + skips[level], widths[level]))
            self.head = nn.Conv2d(width, 2 + 8, 1)

        def forward(self, x):
            b = self.backbone
            skips = [self.full(x)]
            y = b._swish(b._bn0(b._conv_stem(x)))
            for i, block in enumerate(b._blocks):
                y = block(y)
                if i in LEVEL_ENDS:
                    skips.append(y)
            y = skips.pop()
            for up, dec in zip(self.ups, self.dec):
                y = dec(torch.cat([up(y), skips.pop()], 1))
            return self.head(y)

    return LiteUNet()


def bench(widths):
    torch.set_num_threads(int(os.environ.get("THREADS", os.cpu_count() or 2)))
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from unet_torch import measure
    rows = [measure(w, make=lite_unet, outputs=10) for w in widths or [16]]
    for r in rows:
        print(f"PyTorch {torch.__version__}, {torch.get_num_threads()} threads, EfficientNet-Lite0 "
              f"U-Net width {r['width']} ({r['params']} params): train "
              f"{r['train_images_per_s']:.3f} images/s, infer {r['infer_images_per_s']:.3f} images/s")
    out = os.environ.get("LITE_TORCH_OUT") or os.path.join(ROOT, "target/criterion/lite_unet_torch.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        json.dump({"torch": torch.__version__, "threads": torch.get_num_threads(), "rows": rows}, f,
                  indent=1)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "reference":
        reference(sys.argv[2])
    elif len(sys.argv) >= 2 and sys.argv[1] == "bench":
        bench([int(a) for a in sys.argv[2:]])
    else:
        sys.exit(__doc__)

"""FID with the Inception-v3 extractor (quality.extractor: inception) against pytorch-fid itself.

The workflow's CI cannot run this path (pytorch-fid needs torchvision, which does not install beside
the CPU torch 2.13.0 wheel), so it is checked here, by hand, in a separate environment:

    python3 -m venv /tmp/fidenv && /tmp/fidenv/bin/pip install torch==2.14.1 torchvision==0.29.1 \
        pytorch-fid==0.3.0 scipy numpy pillow pyyaml
    PYTHONPATH=. /tmp/fidenv/bin/python benchmarks/check_inception_fid.py [--weights pt_inception-...pth]

Without --weights (no download here) the check writes pytorch-fid's FID Inception network with
random weights to a file of the name pytorch-fid downloads, which tests the loading and the
arithmetic, not Inception's semantics. Two folders of PNG views (two different image
distributions) are scored twice: by panogenpp.quality (InceptionExtractor + frechet_distance, the
fid_table code) and by `python -m pytorch_fid DIR_A DIR_B` run as a user would, with the same file
in its torch.hub cache. The two FIDs must agree.
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from panogenpp.quality import INCEPTION_FILE, InceptionExtractor, frechet_distance


def views(seed: int, n: int, tint: float) -> np.ndarray:
    """n smooth 128x96 'views' (gradient walls, a floor band, blobs): structured, not white noise."""
    r = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:96, 0:128] / np.array([96.0, 128.0])[:, None, None]
    out = []
    for _ in range(n):
        base = r.uniform(0.2, 0.8, 3) + tint
        img = base * (0.6 + 0.4 * yy[..., None]) + 0.2 * r.uniform(-1, 1, 3) * xx[..., None]
        img[int(r.uniform(55, 80)):] *= r.uniform(0.4, 0.9, 3)
        for _ in range(3):
            cy, cx, rad = r.uniform(0, 96), r.uniform(0, 128), r.uniform(5, 20)
            img[(yy * 96 - cy) ** 2 + (xx * 128 - cx) ** 2 < rad ** 2] = r.uniform(0, 1, 3)
        img = img + r.normal(0, 0.02, img.shape)
        out.append(np.clip(img * 255, 0, 255).astype(np.uint8))
    return np.stack(out)


def random_fid_weights(path: Path, calib: np.ndarray) -> None:
    """Random weights; BatchNorm statistics measured on `calib` views (else features are near constant)."""
    import torch
    from pytorch_fid import inception as I

    torch.manual_seed(0)
    net = I._inception_v3(num_classes=1008, aux_logits=False, weights=None)
    net.Mixed_5b, net.Mixed_5c, net.Mixed_5d = (I.FIDInceptionA(192, 32), I.FIDInceptionA(256, 64),
                                                I.FIDInceptionA(288, 64))
    net.Mixed_6b, net.Mixed_6c = I.FIDInceptionC(768, 128), I.FIDInceptionC(768, 160)
    net.Mixed_6d, net.Mixed_6e = I.FIDInceptionC(768, 160), I.FIDInceptionC(768, 192)
    net.Mixed_7b, net.Mixed_7c = I.FIDInceptionE_1(1280), I.FIDInceptionE_2(2048)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.reset_running_stats()
            m.momentum = None  # cumulative average over the calibration batch
    x = torch.from_numpy(calib).permute(0, 3, 1, 2).float().div(127.5).sub(1)
    with torch.no_grad():
        net.train()(torch.nn.functional.interpolate(x, size=(299, 299), mode="bilinear"))
    torch.save(net.state_dict(), path)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", type=Path, help=f"pytorch-fid's {INCEPTION_FILE} (default: random weights)")
    ap.add_argument("--n", type=int, default=120, help="views per set")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="fidcheck_"))
    weights = args.weights
    sets = {"a": views(1, args.n, 0.0), "b": views(2, args.n, 0.15)}
    if weights is None:
        weights = tmp / INCEPTION_FILE
        random_fid_weights(weights, views(3, 32, 0.05))
    for name, imgs in sets.items():
        (tmp / name).mkdir()
        for i, im in enumerate(imgs):
            Image.fromarray(im).save(tmp / name / f"{i:04d}.png")
    ext = InceptionExtractor(weights)
    fa, fb = ext(sets["a"]), ext(sets["b"])
    ours = frechet_distance(fa, fb)
    hub = tmp / "torch_home" / "hub" / "checkpoints"
    hub.mkdir(parents=True)
    os.symlink(weights.resolve(), hub / INCEPTION_FILE)
    env = {**os.environ, "TORCH_HOME": str(tmp / "torch_home")}
    res = subprocess.run([sys.executable, "-m", "pytorch_fid", "--device", "cpu", "--batch-size", "50",
                          "--num-workers", "0", str(tmp / "a"), str(tmp / "b")],
                         env=env, capture_output=True, text=True, check=True)
    ref = float(re.search(r"FID:\s*([0-9.eE+-]+)", res.stdout).group(1))
    self_fid = frechet_distance(fa, fa)
    print(f"extractor: {ext.name}; features {fa.shape}")
    print(f"FID(a, b): panogenpp {ours:.6f}, pytorch-fid {ref:.6f}, relative difference {abs(ours - ref) / ref:.2e}")
    print(f"FID(a, a): panogenpp {self_fid:.2e}")
    # FID(a, a) is not exactly 0: sqrtm of a rank-deficient covariance (N < 2048) is inexact
    ok = abs(ours - ref) <= 1e-3 * ref and abs(self_fid) < 1e-4 * ref
    print("agree" if ok else "DISAGREE")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

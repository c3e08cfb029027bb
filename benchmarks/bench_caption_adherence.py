"""Caption adherence of the base (and adapted) diffusion models: does a generated view follow its caption?

For N sampled training views, each is generated twice from the same noise: once from its own caption
and once from another view's caption (a fixed derangement, the two captions different). Adherence
is the mean over views of

    100 * [cos(image(own caption), own caption) - cos(image(other caption), own caption)]

in the workflow's own CLIP space (features.encoder), with the percentile interval of a bootstrap
over the views. 0: the caption changes nothing the CLIP sees. Text-to-image (the outpainting
setting's first view) and inpainting with the PRM centre crop kept (the inpainting setting).

Needs the run's captions (and, for the adapted rows, its adapters): snakemake --cores 2 all_adapters
[--configfile OVERLAY].

Run: python benchmarks/bench_caption_adherence.py [--config configs/study.yaml] [--views 48]
"""
import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from panogenpp.captions import read_captions  # noqa: E402
from panogenpp.config import add_config_argument, load_config  # noqa: E402
from panogenpp.features.extract import encoder_from_config  # noqa: E402
from panogenpp.generation import EnvironmentGenerator  # noqa: E402
from panogenpp.masks import make_mask  # noqa: E402
from panogenpp.seeding import rng  # noqa: E402
from panogenpp.views import read_rgb, view_path  # noqa: E402
from panogenpp.world import plan  # noqa: E402


def cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12)


def interval(d: np.ndarray, resamples: int = 2000, level: float = 0.95) -> tuple[float, float]:
    g = np.random.default_rng(0)
    means = d[g.integers(len(d), size=(resamples, len(d)))].mean(1)
    return tuple(np.quantile(means, [(1 - level) / 2, (1 + level) / 2]))


def main():
    ap = argparse.ArgumentParser()
    add_config_argument(ap)
    ap.add_argument("--views", type=int, default=48)
    args = ap.parse_args()
    cfg = load_config(*args.config)
    torch.set_num_threads(cfg["diffusion"]["threads"])
    work = ROOT / cfg["work_dir"]
    train = [e["scan"] for e in plan(cfg["seed"], cfg["world"]) if e["split"] == "train"]
    records = [r for s in train for r in read_captions(work / "captions" / f"{s}.jsonl")]
    pick = rng(cfg["seed"], "bench", "caption_adherence").choice(len(records), args.views, replace=False)
    chosen = [records[i] for i in sorted(pick)]
    own = [r["caption"] for r in chosen]
    # the next chosen view with a different caption: a derangement that never pairs equal captions
    other = [next(own[(i + k) % len(own)] for k in range(1, len(own)) if own[(i + k) % len(own)] != own[i])
             for i in range(len(own))]
    keys = [(r["scan"], r["viewpoint"], r["view"]) for r in chosen]
    encoder = encoder_from_config(cfg["features"])
    text = encoder.encode_text(own).numpy()
    g = cfg["generate"]
    h, w = cfg["views"]["height"], cfg["views"]["width"]
    print(f"machine: {platform.machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads; "
          f"{len(own)} training views, {g['steps']} steps, guidance {g['guidance_scale']}; "
          f"{sum(a != b for a, b in zip(own, other))} pairs of different captions")
    adapters = {k: str(work / "adapters" / k) for k in ("text2img", "inpaint")}
    real = [read_rgb(view_path(work / "views" / s, v, ix, cfg["views"]["format"]), "run the views rule")
            for s, v, ix in keys]
    masks = [make_mask("PRM", h, w, rng(cfg["seed"], "bench", "mask", *k)) for k in keys]
    print("| model | setting | adherence (x100 cos) | 95 % interval | CLIP-score own caption |")
    print("|---|---|---|---|---|")
    for label, ad in (("base", None), ("adapted (LoRA)", adapters)):
        if ad is not None and not all((Path(f) / "pytorch_lora_weights.safetensors").exists() for f in ad.values()):
            print(f"| {label} | (no adapters under {work / 'adapters'}) | | | |")
            continue
        t = time.perf_counter()
        gen = EnvironmentGenerator("bench", "outpaint", cfg["diffusion"], ad, g, cfg["views"], cfg["seed"])
        for setting in ("text2img", "inpaint"):
            imgs = {}
            for name, prompts in (("own", own), ("other", other)):
                if setting == "text2img":
                    imgs[name] = gen._run(gen.text2img, prompts, keys)
                else:
                    imgs[name] = gen.inpaint_batch(list(zip(keys, prompts, real, masks)))
            e_own = encoder.embed_images(np.stack(imgs["own"]))
            e_other = encoder.embed_images(np.stack(imgs["other"]))
            d = 100 * (cos(e_own, text) - cos(e_other, text))
            low, high = interval(d)
            print(f"| {label} | {setting} | {d.mean():+.2f} | [{low:+.2f}, {high:+.2f}] | "
                  f"{100 * cos(e_own, text).mean():.2f} |")
        print(f"  ({label}: {time.perf_counter() - t:.0f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()

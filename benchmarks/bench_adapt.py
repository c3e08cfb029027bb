"""LoRA adaptation on the embedded default: training speed, peak memory, and how far
text-to-image samples are from real views before and after adaptation.

Needs the default workflow's captions and adapters (snakemake --cores 2 all_adapters).
The distance is FID's formula on the workflow's own image features (quality.make_extractor: the
tiny CLIP's projected embeddings, as fid_table uses them), and also on 8x6 RGB thumbnails (colour
layout alone), against (a) training-house views, the adaptation's target, and (b) held-out
val_unseen views.

Run: python benchmarks/bench_adapt.py [--samples 96] [--steps 20]
"""
import argparse
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from panogenpp import adapt as A
from panogenpp.captions import read_captions
from panogenpp.diffusion.pipelines import load_pipeline
from panogenpp.features.extract import encoder_from_config
from panogenpp.quality import frechet_distance, make_extractor, thumbnail_features
from panogenpp.views import read_rgb
from panogenpp.world import plan

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=96)
    ap.add_argument("--steps", type=int, default=20, help="LoRA steps timed per adapter")
    args = ap.parse_args()
    cfg = yaml.safe_load((ROOT / "config.yaml").read_text())
    work = ROOT / cfg["work_dir"]
    entries = plan(cfg["seed"], cfg["world"])
    train = [e["scan"] for e in entries if e["split"] == "train"]
    unseen = [e["scan"] for e in entries if e["split"] == "val_unseen"]
    print(f"machine: {platform.machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads")

    pairs = A.training_pairs(work / "views", [work / "captions" / f"{s}.jsonl" for s in train], None, 0)
    acfg = {**cfg["adapt"], "device": "cpu", "dtype": "float32", "steps": args.steps, "checkpoint_every": 10 ** 9}
    for kind in ("text2img", "inpaint"):
        m = A.load_models(cfg["diffusion"][kind])
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t = time.perf_counter()
        with tempfile.TemporaryDirectory() as d:
            A.fit(m, kind, pairs, acfg, d, cfg["seed"], progress=False)
        dt = time.perf_counter() - t
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(f"{kind}: {args.steps / dt:.2f} LoRA steps/s at batch {acfg['batch_size']}, "
              f"{acfg['resolution'][0]}x{acfg['resolution'][1]}, rank {acfg['rank']}; "
              f"peak RSS {rss / 1024:.0f} MB (was {rss0 / 1024:.0f} MB before this adapter)")

    g = np.random.default_rng(0)
    recs = [r for s in train for r in read_captions(work / "captions" / f"{s}.jsonl")]
    picks = [recs[i] for i in g.choice(len(recs), args.samples, replace=False)]
    prompts = [r["caption"] for r in picks]
    extractor = make_extractor(cfg["quality"], encoder_from_config(cfg["features"]))
    measures = {"FID[" + extractor.name + "]": extractor, "thumbnail-FD": thumbnail_features}
    train_imgs = np.stack([read_rgb(work / "views" / r["scan"] / r["viewpoint"] / f"{r['view']}.png", "")
                           for r in picks])
    unseen_views = [p for s in unseen for p in (work / "views" / s).glob("*/*.png")]
    unseen_imgs = np.stack([read_rgb(unseen_views[i], "")
                            for i in g.choice(len(unseen_views), args.samples, replace=False)])
    real = {m: (f(train_imgs), f(unseen_imgs)) for m, f in measures.items()}
    w, h = cfg["views"]["width"], cfg["views"]["height"]
    d = cfg["diffusion"]
    pipe = load_pipeline(d["text2img"], False, d["device"], d["dtype"], d["attention"], d["vae_slicing"])
    for name, scale in (("base", None), ("adapted", 1.0)):
        if name == "adapted":
            pipe.load_lora_weights(work / "adapters" / "text2img")
        imgs = []
        for s in range(0, len(prompts), 16):
            gens = [torch.Generator().manual_seed(i) for i in range(s, min(s + 16, len(prompts)))]
            res = pipe(prompts[s:s + 16], height=h, width=w, num_inference_steps=cfg["generate"]["steps"],
                       guidance_scale=cfg["generate"]["guidance_scale"], generator=gens, output_type="np").images
            imgs += [np.clip(np.rint(r * 255), 0, 255).astype(np.uint8) for r in res]
        for m, f in measures.items():
            feats = f(np.stack(imgs))
            print(f"text-to-image {name}: {m} to training views {frechet_distance(feats, real[m][0]):.3f}, "
                  f"to val_unseen views {frechet_distance(feats, real[m][1]):.3f} ({len(prompts)} samples)")
    for m in measures:
        print(f"reference {m}: training vs val_unseen real views {frechet_distance(*real[m]):.3f}")


if __name__ == "__main__":
    main()

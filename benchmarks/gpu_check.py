"""The real run's pieces on one GPU, at real size, in under 5 minutes: the figures profiles/slurm's GPU
requests and the real config's batch sizes rest on.

On the stand-ins of tools.standins (random weights, published architectures), loaded by the
project's own loaders, in configs/real.yaml's dtypes and batch sizes:
  1. SD 2-inpainting: StableDiffusionInpaintPipeline at 512 x 512, bf16, 36 views a call with
     guidance 7.5 (a panorama's views; the UNet sees 72) -> images per second per denoising step;
  2. a LoRA step through panogenpp.adapt.fit: rank 64, batch 8, 512 x 512, bf16 weights with bf16
     mixed precision, gradient checkpointing -> seconds per step, peak GPU memory;
  3. view features: panogenpp.features' ClipEncoder, CLIP ViT-B/16 + the ViT-B/16 ImageNet classifier,
     batch 128, 640 x 480 views (preprocessing on the CPU included, as the features rule runs) -> views/s;
  4. DUET at real.yaml's width and depth (LXMERT-initialised): fine-tuning iterations at batch 8 and
     pre-training iterations at batch 64 on a Matterport3D-shaped graph (tools.fullscale) with random
     512 + 1000 features -> seconds per iteration.

    python benchmarks/gpu_check.py --out benchmarks/out/gpu_check.json          # on the GPU machine
    python benchmarks/gpu_check.py --device cpu --small --dtype float32 --out /tmp/check.json  # its code on a CPU

--small uses the one-layer stand-ins, 64 x 64 frames, 2 views a call and fewer iterations: it checks the
script, not speed.
"""
import argparse
import copy
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]  # tools/, and bench_realsize's timers

import numpy as np
import torch
from PIL import Image

from bench_realsize import peak_mb, sync, timed_calls
from tools import standins

SD2INP, CLIP, VIT = ("stabilityai/stable-diffusion-2-inpainting", "openai/clip-vit-base-patch16",
                     "google/vit-base-patch16-224")
BERT, LXMERT = "bert-base-uncased", "unc-nlp/lxmert-base-uncased"


def reset_peak(dev: str) -> None:
    if dev.startswith("cuda"):
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()


def inpainting(folder: Path, dev: str, dtype: str, res: int, views: int, steps: int) -> dict:
    from panogenpp.diffusion.pipelines import load_pipeline

    pipe = load_pipeline(str(folder), True, dev, dtype, "sdpa", False)
    image = Image.fromarray(np.random.default_rng(0).integers(0, 256, (res, res, 3), dtype=np.uint8))
    mask = Image.fromarray(np.full((res, res), 255, np.uint8), "L")
    call = dict(prompt=["a photo of a living room with a sofa"] * views, image=[image] * views,
                mask_image=[mask] * views,
                height=res, width=res, guidance_scale=7.5, output_type="np")
    pipe(**call, num_inference_steps=1)  # warm-up
    reset_peak(dev)
    sync(dev)
    t = time.perf_counter()
    pipe(**call, num_inference_steps=steps)
    sync(dev)
    s = time.perf_counter() - t
    del pipe
    return {"inpaint_views_per_call": views, "inpaint_steps": steps, "inpaint_s_per_call": round(s, 2),
            "inpaint_images_per_s_per_step": round(views * steps / s, 2), "inpaint_peak_mb": round(peak_mb(dev))}


def lora(folder: Path, dev: str, dtype: str, res: int, batch: int, steps: int, tmp: Path) -> dict:
    from panogenpp import adapt

    rng = np.random.default_rng(0)
    pairs = []
    for i in range(16):
        p = tmp / f"view{i}.jpg"
        Image.fromarray(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)).save(p)
        pairs.append((p, "a photo of a kitchen with a stove"))
    m = adapt.load_models(str(folder), dtype, dev)
    stamps = timed_calls(m.unet)
    cfg = {"device": dev, "dtype": dtype, "rank": 64, "alpha": 64, "dropout": 0.0, "text_encoder": True,
           "unet_targets": "self_attention",
           "lr": 1e-7, "weight_decay": 0.0, "batch_size": batch, "grad_accum": 1,
           "steps": steps, "resolution": [res, res],
           "mixed_precision": "bf16" if dtype == "bfloat16" else "no", "gradient_checkpointing": True,
           "min_snr_gamma": None, "noise_offset": 0.0,
           "mask_strategy": "PRM", "checkpoint_every": 10**9}
    reset_peak(dev)
    adapt.fit(m, "inpaint", pairs, cfg, tmp / "adapter", seed=0, progress=False)
    sync(dev)
    # one UNet forward a step; the steps between the second stamp and the last are whole (the first warms up)
    s = (stamps[-1] - stamps[1]) / (steps - 2)
    del m
    return {"lora_rank": 64, "lora_batch": batch, "lora_s_per_step": round(s, 3), "lora_peak_mb": round(peak_mb(dev))}


def features(clip: Path, vit: Path, dev: str, n: int) -> dict:
    from panogenpp.features.encoders import ClipEncoder

    enc = ClipEncoder(str(clip), pre_projection=False, logits="imagenet", logits_model=str(vit), device=dev,
                      dtype="float32", batch_size=128, prompt="a photo of", crops=1, zero_shot_classes={})
    views = np.random.default_rng(0).integers(0, 256, (n, 480, 640, 3), dtype=np.uint8)
    enc.encode(views[:8])  # warm-up
    sync(dev)
    t = time.perf_counter()
    rows = enc.encode(views)
    sync(dev)
    s = time.perf_counter() - t
    return {"features_dim": int(rows.shape[1]), "features_views_per_s": round(n / s, 1)}


def duet(bert: Path, lxmert: Path, dev: str, small: bool, ft_iters: int, pre_iters: int, tmp: Path) -> dict:
    from panogenpp.agent import finetune, pretrain
    from panogenpp.config import load_config
    from panogenpp.features import write_shard
    from panogenpp.mp3d import load_graph, load_scans
    from tools.fullscale import write_dataset

    write_dataset(tmp / "shaped", scans=(3, 1, 1), viewpoints=400)
    conn, ann = tmp / "shaped/data/connectivity", tmp / "shaped/data/annotations"
    cfg = copy.deepcopy(load_config(ROOT / "configs/real.yaml")["agent"])
    cfg["device"] = dev
    cfg["tokenizer"]["name"] = str(bert)
    cfg["model"]["lxmert_init"] = str(lxmert)
    if small:
        cfg["model"].update(text_layers=1, cross_layers=1, pano_layers=1)
    rng = np.random.default_rng(0)
    feats = tmp / "orig.h5"
    write_shard(feats, [(s, vp, rng.standard_normal((36, 512 + 1000)).astype(np.float32))
                        for s in load_scans(conn / "scans.txt") for vp in load_graph(conn, s).nodes], 640, 480, 60)
    common = dict(connectivity_dir=conn, features={"original": feats}, generated=[], tokenizer_dir=bert, seed=0)
    out = {}
    for name, iters, run in (
            ("finetune", ft_iters, lambda c: finetune(c, train_annotations=[ann / "R2R_train.json"], val_annotations={},
                                                      replace_prob=0.0, init=None, out_dir=tmp / "ft", **common)),
            ("pretrain", pre_iters, lambda c: pretrain(c, annotations=[ann / "R2R_train.json"], out_dir=tmp / "pre",
                                                       **common))):
        times = []
        for n in (1, 1 + iters):  # the difference removes set-up and the first (warm-up) iteration
            c = copy.deepcopy(cfg)
            c[name].update(iterations=n, checkpoint_every=n, **({"eval_every": n} if name == "finetune" else {}))
            reset_peak(dev)
            sync(dev)
            t = time.perf_counter()
            run(c)
            sync(dev)
            times.append(time.perf_counter() - t)
        out[f"duet_{name}_batch"] = cfg[name]["batch_size"]
        out[f"duet_{name}_s_per_iteration"] = round((times[1] - times[0]) / iters, 3)
        out[f"duet_{name}_peak_mb"] = round(peak_mb(dev))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--small", action="store_true",
                    help="one-layer stand-ins, 64 px, few iterations: a check of the script")
    ap.add_argument("--dtype", default="bfloat16", help="diffusion dtype; float32 for a CPU without bf16 units "
                    "(AVX2 only: bf16 is emulated there, tens of times slower)")
    ap.add_argument("--models", help="stand-ins folder to reuse (default: built in a temporary folder)")
    ap.add_argument("--out", required=True, help="JSON file for the figures")
    args = ap.parse_args()
    dev, small = args.device, args.small
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        models = Path(args.models) if args.models else tmp / "standins"
        standins.build(models, [SD2INP, CLIP, VIT, BERT, LXMERT], size="small" if small else "full")
        built = time.perf_counter() - t0
        res = 64 if small else 512
        fig = {"device": torch.cuda.get_device_name() if dev.startswith("cuda")
                         else platform.processor() or platform.machine(),
               "torch": torch.__version__, "small": small,
               "diffusion_dtype": args.dtype, "standins_build_s": round(built)}
        fig.update(inpainting(models / SD2INP, dev, args.dtype, res, 2 if small else 36, 2 if small else 10))
        fig.update(lora(models / SD2INP, dev, args.dtype, res, 8, 3 if small else 8, tmp))
        fig.update(features(models / CLIP, models / VIT, dev, 64 if small else 1024))
        fig.update(duet(models / BERT, models / LXMERT, dev, small, 2 if small else 10, 2 if small else 5, tmp))
    fig["total_s"] = round(time.perf_counter() - t0)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(fig, indent=1) + "\n")
    print(json.dumps(fig))


if __name__ == "__main__":
    main()

"""The adaptation and generation code paths at Stable Diffusion 2.1's real size (random weights).

The issues ask for the real model's speed in bf16 against fp32. No SD weights exist offline, so the
components are built from SD 2.1-base's published architecture (UNet 865 M parameters, OpenCLIP
ViT-H text tower 340 M, VAE 84 M) with random weights; speed does not depend on the values.

Measured, one dtype per process (so peak memory is that dtype's):
  * LoRA training steps through `panogenpp.adapt.fit` (the loop the adapt rule runs: frozen base,
    rank-64 LoRA on UNet and text-encoder attention, the Eq. 2 loss), seconds per step from the
    times between successive UNet calls, the first (warm-up) step dropped;
  * generation: UNet forward passes with classifier-free guidance (batch 2B), images per second
    per denoising step, as StableDiffusionInpaintPipeline runs them (9 input channels).

Run (one line per case; on a GPU add --device cuda and use the defaults' real batch sizes):
  python benchmarks/bench_realsize.py --dtype float32 --mixed-precision no
  python benchmarks/bench_realsize.py --dtype bfloat16 --mixed-precision bf16
CPU context: --resolution 256 --train-steps 4 --gen-batch 2 keep it to minutes.
"""
import argparse
import json
import platform
import resource
import tempfile
import time
from pathlib import Path

import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tools/

import torch

from panogenpp import adapt as A
from tools import standins
from panogenpp.devices import torch_dtype

ROOT = Path(__file__).resolve().parents[1]

def build(kind: str, dtype: torch.dtype, device: str) -> A.Models:
    """Frozen SD-2.1-size components (tools.standins: the published architecture) in `dtype`, as
    adapt.load_models returns them, with the training scheduler."""
    from diffusers import DDPMScheduler

    torch.manual_seed(0)
    c = standins.sd_components("2", inpainting=kind == "inpaint")
    sched = DDPMScheduler.from_config(c["scheduler"].config)
    m = A.Models(c["tokenizer"], c["text_encoder"], c["vae"], c["unet"], sched)
    for mod in (m.text_encoder, m.vae, m.unet):
        mod.requires_grad_(False)
        mod.to(device, dtype)
    return m


def timed_calls(module) -> list[float]:
    """Start times of the module's forward calls, appended as they happen."""
    stamps = []
    forward = module.forward

    def wrapped(*a, **k):
        stamps.append(time.perf_counter())
        return forward(*a, **k)

    module.forward = wrapped
    return stamps


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def peak_mb(device: str) -> float:
    if device.startswith("cuda"):
        return torch.cuda.max_memory_allocated() / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float32", help="frozen base weights: float32 | bfloat16")
    ap.add_argument("--mixed-precision", default="no", help="adapt.mixed_precision: no | bf16")
    ap.add_argument("--kind", default="inpaint", help="text2img | inpaint")
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--batch", type=int, default=8, help="LoRA batch (the paper's 8)")
    ap.add_argument("--train-steps", type=int, default=6)
    ap.add_argument("--gen-batch", type=int, default=36, help="views per generation call (CFG doubles it)")
    ap.add_argument("--gen-calls", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    dev, dt = args.device, torch_dtype(args.dtype)
    res = args.resolution
    views = sorted((ROOT / "work/views").glob("*/*/12.png"))[:16]
    if not views:
        raise SystemExit("work/views is empty: run `snakemake --cores 2 all_views` first")
    pairs = [(p, "a photo of a living room with a sofa and a window") for p in views]
    m = build(args.kind, dt, dev)
    n_unet = sum(p.numel() for p in m.unet.parameters())
    stamps = timed_calls(m.unet)
    cfg = {"device": dev, "rank": 64, "alpha": 64, "dropout": 0.0, "text_encoder": True, "lr": 1e-7,
           "unet_targets": "self_attention",
           "weight_decay": 0.0, "batch_size": args.batch, "grad_accum": 1, "steps": args.train_steps,
           "resolution": [res, res], "mixed_precision": args.mixed_precision, "gradient_checkpointing": True,
           "min_snr_gamma": None, "noise_offset": 0.0, "mask_strategy": "PRM", "checkpoint_every": 10**9}
    if args.train_steps < 3:
        raise SystemExit("--train-steps: at least 3 (the first is warm-up, the last ends with saving)")
    with tempfile.TemporaryDirectory() as tmp:
        A.fit(m, args.kind, pairs, cfg, tmp, seed=0, progress=False)
    # one UNet forward per step (gradient checkpointing re-runs blocks, not UNet.forward); the
    # steps between the second and the last stamp are complete, saving the adapter comes after
    step_s = (stamps[-1] - stamps[1]) / (args.train_steps - 2)
    train_peak = peak_mb(dev)

    # generation: the denoising UNet call of StableDiffusionInpaintPipeline with guidance
    m.unet.eval()
    f = 2 ** (len(m.vae.config.block_out_channels) - 1)
    b = 2 * args.gen_batch
    x = torch.randn(b, m.unet.config.in_channels, res // f, res // f, device=dev, dtype=dt)
    text = torch.randn(b, 77, 1024, device=dev, dtype=dt)
    t = torch.full((b,), 500, device=dev)
    with torch.no_grad():
        m.unet(x, t, text)  # warm-up
        sync(dev)
        t0 = time.perf_counter()
        for _ in range(args.gen_calls):
            m.unet(x, t, text)
        sync(dev)
        gen_s = (time.perf_counter() - t0) / args.gen_calls
    out = {"device": torch.cuda.get_device_name() if dev.startswith("cuda")
                     else platform.processor() or platform.machine(),
           "threads": torch.get_num_threads(), "torch": torch.__version__, "kind": args.kind, "dtype": args.dtype,
           "mixed_precision": args.mixed_precision, "unet_params_M": round(n_unet / 1e6, 1), "resolution": res,
           "lora_batch": args.batch, "lora_s_per_step": round(step_s, 3), "lora_peak_mb": round(train_peak),
           "gen_batch": args.gen_batch, "gen_unet_s_per_call": round(gen_s, 3),
           "gen_images_per_s_per_step": round(args.gen_batch / gen_s, 3), "peak_mb": round(peak_mb(dev))}
    print(json.dumps(out))


if __name__ == "__main__":
    main()

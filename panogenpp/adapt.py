"""Domain adaptation of the base diffusion models with LoRA (the paper's Algorithm 1, Eq. 1-2).

LoRA (peft) on the UNet's self-attention projections (attn1's to_q, to_k, to_v, to_out.0: the paper's
Section 3.2 adapts "only the attention weight matrices in the self-attention module"; `unet_targets:
all_attention` adds cross-attention, attn2) and the CLIP text encoder's (q_proj, k_proj, v_proj,
out_proj, all of them self-attention); VAE, UNet and text encoder stay frozen. Each step:
a batch of (view, caption) pairs, z = E_img(x), t ~ U{0..T-1}, eps ~ N(0, I),
z_t = sqrt(abar_t) z + sqrt(1 - abar_t) eps, loss = || target - eps_theta(z_t, E_txt(y), t) ||^2
with the scheduler's prediction type (epsilon, or v for v-prediction models), optionally min-SNR
weighted. The inpainting adapter is trained mask-conditioned: its UNet sees 9 channels,
[noisy latents (4), mask (1), masked-image latents (4)], masks from the configured strategy
(or strategies).

Resumable: a checkpoint every N steps (adapter, optimizer, loss history); every random draw of a
step is seeded from (seed, "adapt", kind, step), so a killed and resumed run ends with the same
weights as an uninterrupted one.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .devices import torch_device
from .diffusion.pipelines import torch_dtype
from .errors import PanogenError
from .io import atomic_path, library_bars_on_terminal_only, progress_bar, run_fingerprint, write_torch
from .masks import make_mask
from .seeding import derive_seed, rng

PROJECTIONS = ["to_q", "to_k", "to_v", "to_out.0"]
# peft matches a target as a suffix of the module's name; in diffusers' transformer blocks attn1 is the
# self-attention, attn2 the cross-attention to the text
UNET_TARGETS = {"self_attention": [f"attn1.{p}" for p in PROJECTIONS],
                "all_attention": [f"{a}.{p}" for a in ("attn1", "attn2") for p in PROJECTIONS]}
TEXT_TARGETS = ["q_proj", "k_proj", "v_proj", "out_proj"]
ADAPTER_FILE = "pytorch_lora_weights.safetensors"


@dataclass
class Models:
    tokenizer: object
    text_encoder: torch.nn.Module
    vae: torch.nn.Module
    unet: torch.nn.Module
    scheduler: object


def load_models(base: str, dtype: str = "float32", device: str = "cpu") -> Models:
    """The components of a diffusers Stable Diffusion folder (or model id), frozen."""
    from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel
    from transformers import CLIPTextModel, CLIPTokenizer

    library_bars_on_terminal_only()
    dt = torch_dtype(dtype)
    device = torch_device(device, "diffusion.device")  # before the models load: a CPU-only torch is one line
    try:
        m = Models(
            CLIPTokenizer.from_pretrained(base, subfolder="tokenizer"),
            CLIPTextModel.from_pretrained(base, subfolder="text_encoder", dtype=dt),
            AutoencoderKL.from_pretrained(base, subfolder="vae", dtype=dt),
            UNet2DConditionModel.from_pretrained(base, subfolder="unet", dtype=dt),
            DDPMScheduler.from_pretrained(base, subfolder="scheduler"),
        )
    except (OSError, ValueError) as exc:
        raise PanogenError(f"adapt: base model {base!r} cannot be loaded ({str(exc).splitlines()[0]}); "
                           "give a diffusers folder or a model id available offline") from None
    for mod in (m.text_encoder, m.vae, m.unet):
        mod.requires_grad_(False)
        mod.to(device)
    return m


def add_adapters(m: Models, rank: int, alpha: float, dropout: float, text_encoder: bool, seed: int,
                 unet_targets: str) -> list:
    """LoRA on the attention projections (unet_targets: self_attention | all_attention); returns the
    trainable parameters."""
    from peft import LoraConfig

    if unet_targets not in UNET_TARGETS:
        raise PanogenError(f"adapt.unet_targets: {unet_targets!r}, expected {' or '.join(UNET_TARGETS)}")
    torch.manual_seed(derive_seed(seed, "adapt", "init"))  # LoRA's A matrices are drawn here
    m.unet.add_adapter(LoraConfig(r=rank, lora_alpha=alpha, lora_dropout=dropout,
                                  init_lora_weights="gaussian", target_modules=UNET_TARGETS[unet_targets]))
    if text_encoder:
        m.text_encoder.add_adapter(LoraConfig(r=rank, lora_alpha=alpha, lora_dropout=dropout,
                                              init_lora_weights="gaussian", target_modules=TEXT_TARGETS))
    params = [p for mod in (m.unet, m.text_encoder) for p in mod.parameters() if p.requires_grad]
    for p in params:  # trainable weights in fp32 even when the frozen base is bf16/fp16
        p.data = p.data.float()
    return params


# ----------------------------------------------------------------------------- data

def training_pairs(views_dir: str | Path, caption_files: list[str | Path], max_panoramas: int | None,
                   seed: int) -> list[tuple[Path, str]]:
    """(view image, caption) pairs of every view of the caption files' scans; with max_panoramas, a
    seeded sample of whole panoramas. A view without its caption is an error, not one pair fewer."""
    from .captions import view_captions

    by_pano: dict[tuple[str, str], list] = {}
    for item, caption in view_captions(views_dir, caption_files):
        by_pano.setdefault((item.scan, item.viewpoint), []).append((item.image_path, caption))
    panos = sorted(by_pano)
    if max_panoramas is not None and max_panoramas < len(panos):
        keep = rng(seed, "adapt", "panoramas").permutation(len(panos))[:max_panoramas]
        panos = [panos[i] for i in sorted(keep)]
    pairs = [pair for pano in panos for pair in by_pano[pano]]
    if not pairs:
        raise PanogenError(f"adapt: no (view, caption) pairs"
                           f" in {', '.join(map(str, caption_files)) or 'no caption files'}; "
                           "run the captions rule first")
    return pairs


def load_batch(pairs, idx, width: int, height: int) -> tuple[torch.Tensor, list[str]]:
    """Images in [-1, 1] (B, 3, H, W) resized to the training resolution, and their captions."""
    from .views import read_rgb, rebuild_views
    from PIL import Image

    imgs = []
    for i in idx:
        a = read_rgb(pairs[i][0], rebuild_views(Path(pairs[i][0]).parents[1]))
        if a.shape[:2] != (height, width):
            a = np.asarray(Image.fromarray(a).resize((width, height), Image.BICUBIC))
        imgs.append(a)
    x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float() / 127.5 - 1
    return x, [pairs[i][1] for i in idx]


# ----------------------------------------------------------------------------- one step

def unet_inputs(m: Models, images: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor,
                masks: torch.Tensor | None):
    """(UNet input, clean latents). Inpainting: [noisy latents, mask, masked-image latents]."""
    sf = m.vae.config.scaling_factor
    dt = m.vae.dtype
    latents = m.vae.encode(images.to(dt)).latent_dist.mean * sf
    noisy = m.scheduler.add_noise(latents, noise.to(latents.dtype), timesteps)
    if masks is None:
        return noisy, latents
    masked = images * (masks < 0.5)  # as StableDiffusionInpaintPipeline: masked pixels become 0
    masked_latents = m.vae.encode(masked.to(dt)).latent_dist.mean * sf
    small = F.interpolate(masks, size=latents.shape[-2:])
    return torch.cat([noisy, small.to(noisy.dtype), masked_latents], dim=1), latents


def training_masks(strategy: str | list[str], n: int, height: int, width: int,
                   g: np.random.Generator) -> torch.Tensor:
    """(n, 1, H, W) masks for an inpainting batch. A list of strategies draws one per mask, so one
    adapter learns every mask it will be used with (PRM in the inpainting setting, the half-view
    canvases of outpainting, which HIM's halves match)."""
    names = [strategy] if isinstance(strategy, str) else list(strategy)
    picks = [names[int(g.integers(len(names)))] for _ in range(n)] if len(names) > 1 else names * n
    return torch.from_numpy(np.stack([make_mask(s, height, width, g) for s in picks]))[:, None]


def draw_noise(shape: tuple, generator: torch.Generator, offset: float = 0.0) -> torch.Tensor:
    """Gaussian noise; with `offset` > 0 plus a per-sample, per-channel constant of that std (offset
    noise). A model pre-trained with it removes the noise's channel means in sampling instead of
    keeping them as the sample's colour; fine-tuning it without would train that away."""
    noise = torch.randn(shape, generator=generator)
    if offset:
        noise = noise + offset * torch.randn((*shape[:2], 1, 1), generator=generator)
    return noise


def loss_fn(scheduler, pred: torch.Tensor, latents: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor,
            min_snr_gamma: float | None) -> torch.Tensor:
    """Eq. 2 with the scheduler's prediction type; also the base models' pre-training loss."""
    if scheduler.config.prediction_type == "v_prediction":
        target = scheduler.get_velocity(latents, noise, timesteps)
    else:
        target = noise
    err = F.mse_loss(pred.float(), target.float(), reduction="none").mean(dim=(1, 2, 3))
    if min_snr_gamma:
        abar = scheduler.alphas_cumprod.to(timesteps.device)[timesteps]
        snr = abar / (1 - abar)
        w = torch.clamp(snr, max=min_snr_gamma) / (snr + 1 if scheduler.config.prediction_type == "v_prediction"
                                                   else snr)
        err = err * w
    return err.mean()


# ----------------------------------------------------------------------------- training

def train_adapter(base: str, kind: str, pairs, cfg: dict, out_dir: str | Path, seed: int,
                  progress: bool = True) -> dict:
    """Train one adapter ("text2img" or "inpaint"); writes {out_dir}/pytorch_lora_weights.safetensors,
    loss.csv, loss.png and adapter.json. Resumes from {out_dir}/checkpoints/ if present."""
    m = load_models(base, cfg["dtype"], cfg["device"])
    info = fit(m, kind, pairs, cfg, out_dir, seed, progress)
    info["base"] = base
    with atomic_path(Path(out_dir) / "adapter.json") as tmp:
        tmp.write_text(json.dumps(info, indent=1) + "\n")
    return info


def fit(m: Models, kind: str, pairs, cfg: dict, out_dir: str | Path, seed: int, progress: bool = True) -> dict:
    """The training loop on loaded models (adapters are added here); see train_adapter."""

    out_dir = Path(out_dir)
    device = torch_device(cfg["device"], "diffusion.device")
    inpaint = kind == "inpaint"
    if inpaint != (m.unet.config.in_channels == 9):
        raise PanogenError(f"adapt: the base model has a UNet with {m.unet.config.in_channels} input channels; "
                           f"the {kind} adapter needs {9 if inpaint else 4}")
    params = add_adapters(m, cfg["rank"], cfg["alpha"], cfg["dropout"], cfg["text_encoder"], seed,
                          cfg["unet_targets"])
    if cfg["gradient_checkpointing"]:
        m.unet.enable_gradient_checkpointing()
    opt = torch.optim.AdamW(params, lr=cfg["lr"], weight_decay=cfg["weight_decay"])
    ckpt_dir = out_dir / "checkpoints"
    # only the same run resumes: settings, base model and training views (Snakemake reruns on a change)
    fp = run_fingerprint({"kind": kind, "seed": seed, "cfg": {k: v for k, v in cfg.items() if k != "checkpoint_every"},
                          "captions": [c for _, c in pairs]},
                         base=m.unet.config.get("_name_or_path"), views=[p for p, _ in pairs])
    start, history = _resume(ckpt_dir, m, opt, fp)
    if 0 < start < cfg["steps"]:  # in the log: a resumed job says where it starts again
        print(f"adapt {kind}: resuming with {start} of {cfg['steps']} steps done before", file=sys.stderr)
    width, height = cfg["resolution"]
    f = 2 ** (len(m.vae.config.block_out_channels) - 1)  # the VAE's downsampling factor
    if width % f or height % f:
        raise PanogenError(f"adapt.resolution: {width}x{height} is not divisible by the VAE's factor {f}")
    steps, accum, bs = cfg["steps"], cfg["grad_accum"], cfg["batch_size"]
    amp = torch.autocast(device_type=device.type, dtype=torch.bfloat16,
                         enabled=cfg["mixed_precision"] == "bf16")
    m.unet.train()
    m.text_encoder.train(cfg["text_encoder"])
    for step in progress_bar(range(start, steps), desc=f"adapt {kind}", progress=progress, initial=start, total=steps):
        opt.zero_grad(set_to_none=True)
        total = 0.0
        for micro in range(accum):
            g = rng(seed, "adapt", kind, step, micro)
            torch.manual_seed(derive_seed(seed, "adapt", kind, step, micro, "torch"))  # LoRA dropout
            idx = g.integers(0, len(pairs), bs)
            images, captions = load_batch(pairs, idx, width, height)
            masks = training_masks(cfg["mask_strategy"], bs, height, width, g) if inpaint else None
            tgen = torch.Generator().manual_seed(derive_seed(seed, "adapt", kind, step, micro, "noise"))
            timesteps = torch.randint(0, m.scheduler.config.num_train_timesteps, (bs,), generator=tgen)
            noise = draw_noise((bs, m.vae.config.latent_channels, height // f, width // f), tgen, cfg["noise_offset"])
            images, timesteps, noise = images.to(device), timesteps.to(device), noise.to(device)
            if masks is not None:
                masks = masks.to(device)
            with amp:
                with torch.no_grad():
                    x, latents = unet_inputs(m, images, noise, timesteps, masks)
                ids = m.tokenizer(captions, padding="max_length", truncation=True,
                                  max_length=m.tokenizer.model_max_length, return_tensors="pt").input_ids.to(device)
                text = m.text_encoder(ids)[0]
                pred = m.unet(x, timesteps, text).sample
                loss = loss_fn(m.scheduler, pred, latents, noise, timesteps, cfg["min_snr_gamma"]) / accum
            loss.backward()
            total += float(loss.detach())
        opt.step()
        history.append((step + 1, total))
        if (step + 1) % cfg["checkpoint_every"] == 0 or step + 1 == steps:
            _checkpoint(ckpt_dir, step + 1, m, opt, history, fp)
    _save_adapter(out_dir, m, inpaint, cfg["text_encoder"])
    _write_history(out_dir, history)
    shutil.rmtree(ckpt_dir, ignore_errors=True)
    return {"kind": kind, "steps": steps, "rank": cfg["rank"], "alpha": cfg["alpha"], "lr": cfg["lr"],
            "unet_targets": cfg["unet_targets"], "text_encoder": cfg["text_encoder"],
            "batch_size": bs, "pairs": len(pairs), "seed": seed,
            "final_loss": float(np.mean([h[1] for h in history[-20:]])) if history else None}


def lora_state(m: Models) -> dict:
    from peft.utils import get_peft_model_state_dict

    state = {f"unet.{k}": v for k, v in get_peft_model_state_dict(m.unet).items()}
    if getattr(m.text_encoder, "peft_config", None):
        state.update({f"text_encoder.{k}": v for k, v in get_peft_model_state_dict(m.text_encoder).items()})
    return state


def _checkpoint(ckpt_dir: Path, step: int, m: Models, opt, history, fingerprint: str) -> None:
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    write_torch(ckpt_dir / f"step_{step:08d}.pt", {"step": step, "lora": lora_state(m), "optimizer": opt.state_dict(),
                                                  "history": history, "fingerprint": fingerprint})
    for old in sorted(ckpt_dir.glob("step_*.pt"))[:-1]:
        old.unlink()


def _resume(ckpt_dir: Path, m: Models, opt, fingerprint: str) -> tuple[int, list]:
    from peft.utils import set_peft_model_state_dict

    found = sorted(ckpt_dir.glob("step_*.pt"))
    if not found:
        return 0, []
    state = torch.load(found[-1], weights_only=True)
    if state.get("fingerprint") != fingerprint:
        print(f"adapt: {found[-1]} is from a run with other settings or views; starting again", file=sys.stderr)
        shutil.rmtree(ckpt_dir)  # else its later step numbers would outrank the new run's checkpoints
        return 0, []
    lora = state["lora"]
    set_peft_model_state_dict(m.unet, {k[5:]: v for k, v in lora.items() if k.startswith("unet.")})
    te = {k[13:]: v for k, v in lora.items() if k.startswith("text_encoder.")}
    if te:
        set_peft_model_state_dict(m.text_encoder, te)
    opt.load_state_dict(state["optimizer"])
    return state["step"], [tuple(h) for h in state["history"]]


def _save_adapter(out_dir: Path, m: Models, inpaint: bool, text_encoder: bool) -> None:
    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline
    from diffusers.utils import convert_state_dict_to_diffusers
    from peft.utils import get_peft_model_state_dict

    cls = StableDiffusionInpaintPipeline if inpaint else StableDiffusionPipeline
    unet_layers = convert_state_dict_to_diffusers(get_peft_model_state_dict(m.unet))
    te_layers = convert_state_dict_to_diffusers(get_peft_model_state_dict(m.text_encoder)) if text_encoder else None
    tmp = out_dir / ".weights.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    cls.save_lora_weights(save_directory=tmp, unet_lora_layers=unet_layers, text_encoder_lora_layers=te_layers,
                          safe_serialization=True)
    (tmp / ADAPTER_FILE).replace(out_dir / ADAPTER_FILE)
    shutil.rmtree(tmp, ignore_errors=True)


def _write_history(out_dir: Path, history) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with atomic_path(out_dir / "loss.csv") as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["step", "loss"])
            w.writerows((s, f"{v:.6f}") for s, v in history)
    fig, ax = plt.subplots(figsize=(5, 3))
    steps = [h[0] for h in history]
    vals = np.array([h[1] for h in history])
    ax.plot(steps, vals, lw=0.6, alpha=0.5, label="loss")
    if len(vals) >= 10:
        k = max(1, len(vals) // 20)
        ax.plot(steps[k - 1:], np.convolve(vals, np.ones(k) / k, mode="valid"), lw=1.5, label=f"mean of {k}")
    ax.set_xlabel("step")
    ax.set_ylabel("Eq. 2 loss")
    ax.legend()
    fig.tight_layout()
    with atomic_path(out_dir / "loss.png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    import argparse

    from .config import add_config_argument, load_config
    from .errors import exit_on_error

    ap = argparse.ArgumentParser(prog="python -m panogenpp.adapt",
                                 description="Train a LoRA adapter of a Stable Diffusion (inpainting) model on "
                                             "(view, caption) pairs: the paper's Algorithm 1.")
    ap.add_argument("--base", required=True, help="diffusers folder or model id of the base model")
    ap.add_argument("--kind", choices=("text2img", "inpaint"), required=True)
    ap.add_argument("--views", required=True, help="views folder {views}/{scan}/{viewpoint}/{ix}.png")
    ap.add_argument("--captions", nargs="+", required=True, help="caption JSONL files (one per scan)")
    ap.add_argument("--out", required=True, help="adapter folder (pytorch_lora_weights.safetensors, loss.csv, ...)")
    ap.add_argument("--seed", type=int, help="default: the config's seed")
    add_config_argument(ap)  # its adapt and diffusion sections are used
    args = ap.parse_args(argv)

    def run():
        cfg = load_config(*args.config)
        acfg = {**cfg["adapt"], "device": cfg["diffusion"]["device"], "dtype": cfg["diffusion"]["dtype"]}
        seed = cfg["seed"] if args.seed is None else args.seed
        pairs = training_pairs(args.views, args.captions, acfg["max_panoramas"], seed)
        print(json.dumps(train_adapter(args.base, args.kind, pairs, acfg, args.out, seed)))

    exit_on_error(run)


if __name__ == "__main__":
    main()

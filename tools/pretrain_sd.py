"""Resumable pre-training of the tiny base diffusion models (the embedded default's SD 2.1 stand-in).

    python -m tools.pretrain_sd --config tools/configs/pretrain_sd.yaml --out models/tiny-sd

The config's `phases` (a list) run in order, each on the generic corpus (tools.corpus), never on the target
domain. A phase is data: its `kind` says what it trains, the rest how.
  vae       AutoencoderKL: L1 + L2 + small KL on random crops (fully convolutional).
  text2img  UNet (4 input channels) + CLIPTextModel jointly, frozen VAE, epsilon prediction, caption
            dropout for classifier-free guidance, EMA weights; continues from the phase before.
            Options: `latents: mean` (posterior means instead of samples), `snr_gamma` (min-SNR
            weighting), `offset_noise`, `text_lr: 0` (the text encoder kept).
  inpaint   UNet with 9 input channels (noisy latents 4 + mask 1 + masked-image latents 4, the
            StableDiffusionInpaintPipeline order); the first inpaint phase starts from the last
            text-to-image UNet (the 5 new conv_in channels zero), later ones continue it; text
            encoder frozen.
The order is the vae phase, the text2img phases, the inpaint phases. Each phase trains for a
wall-clock budget with tools.training.run_phase (checkpoints in `work_dir`, resume on restart).
After the VAE and after the last text-to-image phase both pipeline folders (`{out}/text2img`,
`{out}/inpaint`) are rewritten with what exists so far, and `{out}/metrics.json` records steps,
wall time, losses and the VAE's PSNR on held-out target-domain views. `--init-from` a previous
`--out` folder with `--start-phase` trains only the later phases.
"""

from __future__ import annotations

import os

# Cores here are shared: with the default spinning OpenMP threads, 2 threads run up to 10x slower
# than 1 as soon as another process wants a core (measured: 5.9 vs 0.9 s per VAE step). Must be
# set before torch starts its OpenMP runtime.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
import yaml

from panogenpp.adapt import draw_noise, loss_fn
from panogenpp.errors import PanogenError, exit_on_error
from panogenpp.seeding import derive_seed
from panogenpp.seeding import rng as make_rng

from . import corpus as C
from . import tiny_sd as tiny
from .training import ema_weights, log, run_phase, torch_gen

KINDS = ("vae", "text2img", "inpaint")


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """uint8 (B, H, W, 3) -> float (B, 3, H, W) in [-1, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div(127.5).sub(1.0)


def psnr(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-image PSNR (dB) of images in [-1, 1], measured on the 8-bit [0, 255] scale."""
    a = ((a.clamp(-1, 1) + 1) * 127.5).round()
    b = ((b.clamp(-1, 1) + 1) * 127.5).round()
    mse = (a - b).pow(2).flatten(1).mean(1).clamp_min(1e-10)
    return 10 * torch.log10(255.0**2 / mse)


# ----------------------------------------------------------------------------- masks

def random_masks(rng: np.random.Generator, n: int, height: int, width: int, full_prob: float,
                 grid: int = 4) -> np.ndarray:
    """(n, 1, H, W) float masks, 1 = to be generated. Rectangles, outpainting borders, halves, full.

    Edges snap to multiples of `grid` (the VAE factor), so the latent mask is exact.
    """
    out = np.zeros((n, 1, height, width), np.float32)
    gh, gw = height // grid, width // grid
    for i in range(n):
        u = rng.uniform()
        if u < full_prob:
            out[i] = 1
            continue
        kind = rng.choice(["rect", "rect", "border", "half"])
        if kind == "rect":  # an inpainting hole
            h, w = int(rng.integers(gh // 4, gh * 3 // 4 + 1)), int(rng.integers(gw // 4, gw * 3 // 4 + 1))
            y, x = int(rng.integers(0, gh - h + 1)), int(rng.integers(0, gw - w + 1))
            out[i, 0, y * grid:(y + h) * grid, x * grid:(x + w) * grid] = 1
        elif kind == "border":  # keep a centre crop, generate around it (outpainting)
            h, w = int(rng.integers(gh // 3, gh * 2 // 3 + 1)), int(rng.integers(gw // 3, gw * 2 // 3 + 1))
            y, x = (gh - h) // 2, (gw - w) // 2
            out[i] = 1
            out[i, 0, y * grid:(y + h) * grid, x * grid:(x + w) * grid] = 0
        else:  # one half (the recursive outpainting of a shifted view)
            side = int(rng.integers(4))
            if side == 0:
                out[i, 0, :, : width // 2] = 1
            elif side == 1:
                out[i, 0, :, width // 2:] = 1
            elif side == 2:
                out[i, 0, : height // 2] = 1
            else:
                out[i, 0, height // 2:] = 1
    return out


# ----------------------------------------------------------------------------- phases

@torch.no_grad()
def encode_all(vae, images: np.ndarray, batch: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
    """Posterior mean and std of every image (fp16 to keep the cache small)."""
    means, stds = [], []
    vae.eval()
    for i in range(0, len(images), batch):
        dist = vae.encode(to_tensor(images[i:i + batch]).to(vae.device)).latent_dist
        means.append(dist.mean.half().cpu())
        stds.append(dist.std.half().cpu())
    return torch.cat(means), torch.cat(stds)


@torch.no_grad()
def vae_report(vae, heldout: np.ndarray, generic: np.ndarray) -> dict:
    """PSNR of reconstructions (posterior mode and a sample) on held-out target views, fp32 and fp16 weights."""
    vae.eval()
    x = to_tensor(heldout).to(vae.device)
    out = {}
    for label, model in (("fp32", vae), ("fp16_weights", copy.deepcopy(vae).half().float())):
        vals, vals_s, recs = [], [], []
        for i in range(0, len(x), 50):
            dist = model.encode(x[i:i + 50]).latent_dist
            rec = model.decode(dist.mode()).sample
            recs.append(rec)
            vals.append(psnr(rec, x[i:i + 50]))
            vals_s.append(psnr(model.decode(dist.sample(torch_gen(0, "psnr", i))).sample, x[i:i + 50]))
        out[label] = {"psnr_mode_db": round(float(torch.cat(vals).mean()), 2),
                      "psnr_sample_db": round(float(torch.cat(vals_s).mean()), 2)}
        if label == "fp32":
            rec32 = torch.cat(recs)
        else:
            out["fp16_vs_fp32_max_abs_diff"] = round(float((torch.cat(recs) - rec32).abs().max()), 5)
    g = to_tensor(generic[:250]).to(vae.device)
    out["generic_psnr_mode_db"] = round(float(psnr(vae.decode(vae.encode(g).latent_dist.mode()).sample, g).mean()), 2)
    return out


def save_folders(out: Path, comps: dict, inpaint_unet) -> None:
    tiny.save_pipeline(out / "text2img", comps, inpainting=False)
    tiny.save_pipeline(out / "inpaint", {**comps, "unet": inpaint_unet}, inpainting=True)


def folder_sizes(out: Path) -> dict:
    res = {}
    for sub in ("text2img", "inpaint"):
        d = out / sub
        if d.is_dir():
            res[sub] = {p.parent.name: round(p.stat().st_size / 2**20, 2) for p in d.rglob("*.safetensors")}
            res[sub]["total_mb"] = round(sum(p.stat().st_size for p in d.rglob("*") if p.is_file()) / 2**20, 2)
    return res


@torch.no_grad()
def _stack_rows(rows):
    """Image rows of equal width stacked top to bottom."""
    from PIL import Image

    grid = Image.new("RGB", (rows[0].width, sum(r.height for r in rows)), "white")
    y = 0
    for r in rows:
        grid.paste(r, (0, y))
        y += r.height
    return grid


def sample_grids(out: Path, cfg: dict, heldout: dict, which: tuple[str, ...] = ("text2img", "inpaint")) -> None:
    """samples.png (rows: prompts, columns: seeds) and inpaint_samples.png, from the saved folders."""
    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline
    from PIL import Image, ImageDraw

    s = cfg["samples"]
    W, H = cfg["corpus"]["width"], cfg["corpus"]["height"]

    def label(img: Image.Image, text: str) -> Image.Image:
        canvas = Image.new("RGB", (img.width, img.height + 14), "white")
        canvas.paste(img, (0, 14))
        ImageDraw.Draw(canvas).text((2, 1), text, fill="black")
        return canvas

    if "text2img" in which:
        pipe = StableDiffusionPipeline.from_pretrained(out / "text2img", torch_dtype=torch.float32)
        pipe.set_progress_bar_config(disable=True)
        rows = []
        for prompt in s["prompts"]:
            imgs = [pipe(prompt, height=H, width=W, num_inference_steps=s["steps"], guidance_scale=s["guidance_scale"],
                         generator=torch.Generator().manual_seed(sd)).images[0] for sd in s["seeds"]]
            row = Image.new("RGB", (W * len(imgs), H))
            for j, im in enumerate(imgs):
                row.paste(im, (j * W, 0))
            rows.append(label(row, prompt))
        _stack_rows(rows).save(out / "samples.png")
        log(f"wrote {out / 'samples.png'}")
    if "inpaint" in which:
        pipe = StableDiffusionInpaintPipeline.from_pretrained(out / "inpaint", torch_dtype=torch.float32)
        pipe.set_progress_bar_config(disable=True)
        rng = make_rng(cfg["seed"], "inpaint_samples")
        picks = rng.choice(len(heldout["images"]), size=4, replace=False)
        masks = [np.zeros((H, W), np.float32) for _ in range(4)]
        masks[0][H // 4: 3 * H // 4, W // 4: 3 * W // 4] = 1  # centre hole
        masks[1][:, W // 2:] = 1  # right half (outpainting)
        masks[2][:] = 1
        masks[2][H // 4: 3 * H // 4, W // 4: 3 * W // 4] = 0  # keep the centre
        masks[3][: H // 2] = 1  # top half
        rows = []
        for i, m in zip(picks, masks):
            img = Image.fromarray(heldout["images"][i])
            prompt = str(heldout["captions"][i])
            mimg = Image.fromarray((m * 255).astype(np.uint8))
            res = pipe(prompt, image=img, mask_image=mimg, height=H, width=W, num_inference_steps=s["steps"],
                       guidance_scale=s["guidance_scale"], generator=torch.Generator().manual_seed(0)).images[0]
            masked = (heldout["images"][i] * (1 - m[..., None]) + 127 * m[..., None]).astype(np.uint8)
            row = Image.new("RGB", (W * 3, H))
            for j, im in enumerate((img, Image.fromarray(masked), res)):
                row.paste(im, (j * W, 0))
            rows.append(label(row, prompt[:64]))
        _stack_rows(rows).save(out / "inpaint_samples.png")
        log(f"wrote {out / 'inpaint_samples.png'}")


def phase_plan(phases: list[dict]) -> dict[str, dict]:
    """The phases by name, in order, checked: one vae phase first, then the text2img, then the inpaint phases."""
    names = [p["name"] for p in phases]
    if len(set(names)) != len(names):
        raise PanogenError(f"phases: {', '.join(names)}: every phase needs its own name")
    kinds = [p["kind"] for p in phases]
    bad = [n for n, k in zip(names, kinds) if k not in KINDS]
    if bad:
        raise PanogenError(f"phases.{bad[0]}.kind: {kinds[names.index(bad[0])]!r}, expected one of {', '.join(KINDS)}")
    order = [KINDS.index(k) for k in kinds]
    if kinds[:1] != ["vae"] or kinds.count("vae") != 1 or order != sorted(order) or "inpaint" not in kinds:
        raise PanogenError(f"phases: {', '.join(f'{n} ({k})' for n, k in zip(names, kinds))}: expected one vae "
                           "phase first, then the text2img phases, then at least one inpaint phase")
    return {p["name"]: p for p in phases}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.pretrain_sd", description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="tools/configs/pretrain_sd.yaml")
    ap.add_argument("--out", default="models/tiny-sd")
    ap.add_argument("--smoke", action="store_true", help="a few steps per phase in a scratch work dir")
    ap.add_argument("--no-samples", action="store_true")
    ap.add_argument("--device", default="cpu", help="cpu, cuda, ... (noise is drawn on the CPU either way)")
    ap.add_argument("--init-from", type=Path, help="a previous run's --out folder (e.g. models/tiny-sd): start from "
                    "its weights and tokenizer instead of the phases before --start-phase")
    ap.add_argument("--start-phase", help="with --init-from: the first phase to train (a name in the config's phases)")
    ap.add_argument("--stop-after", help="the last phase to train (default: the last one)")
    args = ap.parse_args(argv)
    if (args.init_from is None) != (args.start_phase is None):
        ap.error("--init-from and --start-phase go together")
    if args.init_from and not (args.init_from / "text2img" / "model_index.json").is_file():
        ap.error(f"--init-from {args.init_from}: no text2img/model_index.json there (expected a pretrain --out folder)")
    return train(args)


def train(args) -> int:
    cfg = yaml.safe_load(Path(args.config).read_text())
    phases = phase_plan(cfg["phases"])
    names = list(phases)
    for flag, name in (("--start-phase", args.start_phase), ("--stop-after", args.stop_after)):
        if name is not None and (name not in names or (flag == "--start-phase" and name == names[0])):
            raise PanogenError(f"{flag} {name}: not a phase after the first of {args.config} ({', '.join(names[1:])})")
    start = names.index(args.start_phase) if args.start_phase else 0
    stop = names.index(args.stop_after) if args.stop_after else len(names) - 1
    selected = names[start:stop + 1]
    kind = {n: phases[n]["kind"] for n in names}
    first_inpaint = next(i for i, n in enumerate(names) if kind[n] == "inpaint")
    if args.smoke:
        cfg["work_dir"] = str(Path(cfg["work_dir"]) / "smoke")
        for pc in phases.values():
            pc.update(max_steps=3, minutes=0.5, warmup_steps=2)
        cfg["samples"].update(steps=2, seeds=[0])
    torch.set_num_threads(int(cfg["threads"]))
    torch.manual_seed(cfg["seed"])
    work, out = Path(cfg["work_dir"]), Path(args.out)
    work.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    cc = cfg["corpus"]
    heldout = C.corpus_from_config(cc, "heldout")
    generic = C.corpus_from_config(cc, "generic")
    images, captions = generic["images"], [str(c) for c in generic["captions"]]
    if args.smoke:
        images, captions = images[:64], captions[:64]
    log(f"corpus: {len(images)} generic images, {len(heldout['images'])} held-out target views")
    overlap = set(map(str, generic["scans"])) & set(map(str, heldout["scans"]))
    assert not overlap, f"held-out scans leak into the corpus: {sorted(overlap)[:3]}"

    mc = cfg["models"]
    tok_dir = work / "tokenizer"
    from transformers import CLIPTokenizer
    if args.init_from:  # the token ids must stay those the loaded text encoder was trained with
        tok_dir = args.init_from / "text2img" / "tokenizer"
    elif not (tok_dir / "tokenizer.json").is_file() or not any((work / f"{n}.pt").is_file() for n in names):
        # learned anew with the run: a resumed run keeps the one its weights know
        tiny.train_tokenizer(captions, mc["text"]["vocab_size"], mc["text"]["max_length"]).save_pretrained(tok_dir)
    tokenizer = CLIPTokenizer.from_pretrained(tok_dir, model_max_length=mc["text"]["max_length"])
    ids_all = tokenizer(captions, padding="max_length", max_length=tokenizer.model_max_length, truncation=True,
                        return_tensors="pt").input_ids
    uncond = tokenizer([""], padding="max_length", max_length=tokenizer.model_max_length,
                       return_tensors="pt").input_ids
    torch.manual_seed(derive_seed(cfg["seed"], "init") % (2**63))
    comps = tiny.build_tiny_components(mc, tokenizer=tokenizer)
    if args.init_from:
        from diffusers import AutoencoderKL, UNet2DConditionModel
        from transformers import CLIPTextModel
        src = args.init_from / "text2img"
        comps.update(vae=AutoencoderKL.from_pretrained(src, subfolder="vae", dtype=torch.float32),
                     unet=UNet2DConditionModel.from_pretrained(src, subfolder="unet", dtype=torch.float32),
                     text_encoder=CLIPTextModel.from_pretrained(src, subfolder="text_encoder", dtype=torch.float32))
        log(f"initialised from {src}; training from phase {args.start_phase}")
    dev = torch.device(args.device)
    vae, unet, te = (comps[k].to(dev) for k in ("vae", "unet", "text_encoder"))
    train_sched = tiny.build_scheduler(mc["scheduler"], "ddpm")
    metrics_path = out / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() and not args.smoke else {}
    if args.init_from and (args.init_from / "metrics.json").is_file():  # the phases not run here
        metrics = {**json.loads((args.init_from / "metrics.json").read_text()), **metrics}
    metrics["params"] = {k: tiny.n_params(comps[k]) for k in ("vae", "unet", "text_encoder")}
    metrics["corpus"] = {"generic_images": int(len(images)), "heldout_target_views": int(len(heldout["images"])),
                         "generic_families": cc["generic"]["families"], "heldout_families": cc["heldout"]["families"],
                         "vocab_size": len(tokenizer)}
    seed, N = cfg["seed"], len(images)
    Hh, Ww = cc["height"], cc["width"]

    def write_metrics():
        metrics["sizes_mb"] = folder_sizes(out)
        metrics_path.write_text(json.dumps(metrics, indent=2))

    def phase(name, models, groups, step_fn, ema=True):
        return run_phase(name, phases[name], cfg, "models", work, models, groups, step_fn,
                         ema_modules=models if ema else None)

    # ---- the VAE
    vae_name = names[0]
    pc = phases[vae_name]
    ch, cw = pc["crop"]

    def vae_step(step):
        r = make_rng(seed, "vae", step)
        idx = r.integers(N, size=pc["batch_size"])
        ys, xs = r.integers(0, Hh - ch + 1, size=len(idx)), r.integers(0, Ww - cw + 1, size=len(idx))
        flip = r.uniform(size=len(idx)) < 0.5
        batch = np.stack([(images[i, y:y + ch, x:x + cw][:, ::-1] if f else images[i, y:y + ch, x:x + cw])  # h-flip
                          for i, y, x, f in zip(idx, ys, xs, flip)])
        if pc["color_gain"] > 0:  # per-channel gains (tinted light): the VAE must keep any colour cast
            g = 1 + r.uniform(-pc["color_gain"], pc["color_gain"], size=(len(idx), 1, 1, 3))
            batch = np.clip(batch * g + 0.5, 0, 255).astype(np.uint8)
        x = to_tensor(batch).to(dev)
        dist = vae.encode(x).latent_dist
        rec = vae.decode(dist.sample(torch_gen(seed, "vae_noise", step))).sample
        l1, l2, kl = (rec - x).abs().mean(), (rec - x).pow(2).mean(), dist.kl().mean()
        return l1 + pc["l2_weight"] * l2 + pc["kl_weight"] * kl, {"l1": l1.item(), "l2": l2.item(), "kl": kl.item()}

    unet.requires_grad_(False)
    te.requires_grad_(False)
    if start == 0:
        s = phase(vae_name, {"vae": vae}, [{"params": list(vae.parameters()), "lr": pc["lr"]}], vae_step, ema=False)
    else:
        s = metrics[vae_name]
    vae.eval().requires_grad_(False)
    lat_path = work / "latents.pt"
    lat = torch.load(lat_path, weights_only=True) if lat_path.is_file() and not args.smoke else {}
    if lat.get("vae_step") == s["steps"] and len(lat["mean"]) == N:  # cache of this very VAE
        mean, std = lat["mean"], lat["std"]
    else:
        t0 = time.time()
        mean, std = encode_all(vae, images)
        torch.save({"mean": mean, "std": std, "vae_step": s["steps"]}, lat_path)
        log(f"encoded {N} latents in {time.time() - t0:.0f} s")
    if start == 0:
        sub = mean[:1000].float() + std[:1000].float() * torch.randn(mean[:1000].shape, generator=torch_gen(seed, "sf"))
        sf = float(1.0 / sub.std())
        vae.register_to_config(scaling_factor=sf)
        metrics[vae_name] = {**s, "scaling_factor": round(sf, 5), **vae_report(vae, heldout["images"], images)}
        log(f"{vae_name}: {metrics[vae_name]}")
        unet.eval()
        save_folders(out, comps, tiny.inpaint_unet_from(unet))
        write_metrics()
    else:  # the loaded VAE keeps the scaling factor its UNets were trained with
        sf = float(vae.config.scaling_factor)

    def latents_for(idx, gen, pc):
        m, sd = mean[idx].float(), std[idx].float()
        if pc["latents"] == "mean":
            return (m * sf).to(dev)
        return ((m + sd * torch.randn(m.shape, generator=gen)) * sf).to(dev)

    def noise_like(z, gen, pc):
        return draw_noise(tuple(z.shape), gen, pc["offset_noise"]).to(dev)

    def cond_ids(idx, r, p_drop):
        ids = ids_all[idx].clone()
        drop = torch.from_numpy(r.uniform(size=len(idx)) < p_drop)
        ids[drop] = uncond[0]
        return ids.to(dev)

    # ---- text-to-image phases: the UNet and the text encoder, each phase from the EMA weights of the one before
    def t2i_phase(name):
        pc = phases[name]

        def t2i_step(step):
            r = make_rng(seed, name, step)
            g = torch_gen(seed, f"{name}_noise", step)
            idx = torch.from_numpy(r.integers(N, size=pc["batch_size"]))
            z = latents_for(idx, g, pc)
            noise = noise_like(z, g, pc)
            t = torch.randint(0, train_sched.config.num_train_timesteps, (len(idx),), generator=g).to(dev)
            h = te(cond_ids(idx, r, pc["caption_dropout"]))[0]
            pred = unet(train_sched.add_noise(z, noise, t), t, h).sample
            return loss_fn(train_sched, pred, z, noise, t, pc["snr_gamma"]), {}

        # text_lr 0 keeps the text encoder, so that an inpainting UNet trained with it stays valid
        models = {"unet": unet, "text_encoder": te} if pc["text_lr"] > 0 else {"unet": unet}
        groups = [{"params": list(unet.parameters()), "lr": pc["lr"]}]
        if pc["text_lr"] > 0:
            groups.append({"params": list(te.parameters()), "lr": pc["text_lr"]})
        for m in models.values():
            m.train().requires_grad_(True)
        metrics[name] = phase(name, models, groups, t2i_step)
        ema = ema_weights(work, name)
        for k, m in models.items():
            m.load_state_dict(ema[k])
        unet.eval().requires_grad_(False)
        te.eval().requires_grad_(False)

    for name in selected:
        if kind[name] == "text2img":
            t2i_phase(name)
    if start <= first_inpaint:  # the inpainting UNet starts from the text-to-image one
        iunet = tiny.inpaint_unet_from(unet)
        save_folders(out, comps, iunet)
        write_metrics()
        if not args.no_samples:
            sample_grids(out, cfg, heldout, ("text2img",))
    else:  # a later inpaint phase continues the inpainting UNet of --init-from
        from diffusers import UNet2DConditionModel
        iunet = UNet2DConditionModel.from_pretrained(args.init_from / "inpaint", subfolder="unet", dtype=torch.float32)
    vae_factor = 2 ** (len(vae.config.block_out_channels) - 1)

    # ---- inpainting phases
    def inp_step(step, name, pc, iunet):
        r = make_rng(seed, name, step)
        g = torch_gen(seed, f"{name}_noise", step)
        idx_np = r.integers(N, size=pc["batch_size"])
        idx = torch.from_numpy(idx_np)
        z = latents_for(idx, g, pc)
        m = torch.from_numpy(random_masks(r, len(idx), Hh, Ww, pc["full_mask_prob"], vae_factor)).to(dev)
        x = to_tensor(images[idx_np]).to(dev)
        with torch.no_grad():
            # as StableDiffusionInpaintPipeline: masked image = image * (mask < 0.5), sampled latents
            mz = vae.encode(x * (m < 0.5)).latent_dist.sample(g) * sf
            h = te(cond_ids(idx, r, pc["caption_dropout"]))[0]
        ml = F.interpolate(m, size=z.shape[-2:])
        noise = noise_like(z, g, pc)
        t = torch.randint(0, train_sched.config.num_train_timesteps, (len(idx),), generator=g).to(dev)
        inp = torch.cat([train_sched.add_noise(z, noise, t), ml, mz], dim=1)
        pred = iunet(inp, t, h).sample
        return loss_fn(train_sched, pred, z, noise, t, pc["snr_gamma"]), {}

    for name in selected:
        if kind[name] == "inpaint":
            pc = phases[name]
            iunet = iunet.to(dev).train().requires_grad_(True)
            metrics[name] = phase(name, {"unet": iunet}, [{"params": list(iunet.parameters()), "lr": pc["lr"]}],
                                  lambda step, name=name, pc=pc: inp_step(step, name, pc, iunet))
            iunet.load_state_dict(ema_weights(work, name)["unet"])
            iunet = iunet.eval().requires_grad_(False)
    save_folders(out, comps, iunet)
    write_metrics()
    if not args.no_samples:
        sample_grids(out, cfg, heldout, ("inpaint",))
    log(f"all phases done: {json.dumps(metrics)}")
    return 0


if __name__ == "__main__":
    sys.exit(exit_on_error(main))

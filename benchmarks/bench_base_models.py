"""The base diffusion models: do they follow the prompt and the kept context, and how far are their
samples from real views? For one or more model folders side by side (issue 4: "text-to-image
samples show recognisable indoor scenes").

1. Reliance on the caption: the UNet's epsilon MSE on held-out target-domain views (the pre-training
   corpus's `heldout` set, encoded with the model's VAE, posterior mean) at fixed timesteps, with the
   view's own caption, with another view's caption (shuffled), and with the empty caption. Equal
   numbers mean the UNet ignores the text.
2. Prompt following: for every room type, `--seeds` samples of "a photo of a {room}"; a judge
   classifies each sample's room and the accuracy is compared with chance (1 / number of rooms).
   The judge is a linear probe (benchmarks/bench_features.fit_probe) on models/tiny-clip features,
   fitted on generic-corpus images labelled with the room named in their caption, and its own
   accuracy on held-out corpus images and on target views is printed beside it, so that a low
   sample score can be told apart from a weak judge.
3. Distance of samples from real views: `--fid-samples` samples with the captions of held-out
   target-domain views, FID's formula (quality.frechet_distance) on the tiny CLIP's projected
   embeddings (quality.EncoderExtractor, as fid_table), against those views and against as many
   generic-corpus views, at each of `--fid-steps` sampling steps.
4. Reliance of an inpainting UNet (`--inpaint` folders) on the kept context: its epsilon MSE on
   the held-out target views with random masks (pretrain.random_masks) and the view's own
   masked-image latents, against another view's masked-image latents under the same mask. And
   in sampling (6 Euler-a steps, guidance 4, keep the centre, generate the border): the L1
   error of the kept region without paste-back, and the seed colour of 5.
5. Seed colour, for both kinds of pipeline: over `--seeds` x 3 seeds of one prompt (and one kept
   view), the correlation of each latent channel's mean in the sample with that in the initial
   noise (near 1: the seed, not the prompt or context, sets the colour), and its cause, the
   regression slope of the UNet's predicted epsilon channel means on the noise's at t = 999 (0:
   the noise's means are never removed; 1: they are).

Run: OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_base_models.py \
        --models models/tiny-sd/text2img work/tiny-sd-new/text2img [--seeds 8 --steps 20] \
        --inpaint models/tiny-sd/inpaint work/tiny-sd-new/inpaint
The corpus comes from tools/configs/pretrain_sd.yaml's cache (rendered there when absent, ~4 min).
(figures go to benchmarks/RESULTS.md by hand)
"""
import argparse
import platform
import time
from pathlib import Path

import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tools/

import numpy as np
import torch
import torch.nn.functional as F
import yaml
from bench_features import fit_probe

from tools import corpus as C
from tools.pretrain_sd import random_masks, to_tensor
from panogenpp.features.encoders import ClipEncoder
from panogenpp.quality import EncoderExtractor, frechet_distance
from panogenpp.world.layout import ROOM_TYPES

TIMESTEPS = (999, 900, 700, 500, 200, 50)


def caption_room(caption: str) -> int:
    """Index of the room type named in a corpus caption, -1 when none is."""
    hits = [(caption.find(r), i) for i, r in enumerate(ROOM_TYPES) if r in caption]
    return min(hits)[1] if hits else -1


def load_corpus(config: str) -> tuple[dict, dict]:
    cc = yaml.safe_load(Path(config).read_text())["corpus"]
    return C.corpus_from_config(cc, "generic"), C.corpus_from_config(cc, "heldout")


def mse_by_timestep(train_sched, z: torch.Tensor, seed: int, predict) -> dict:
    """{t: one epsilon MSE per prediction of `predict(noisy, t)`} at each of TIMESTEPS, the noise
    seeded once for all of them."""
    g = torch.Generator().manual_seed(seed)
    out = {}
    for tv in TIMESTEPS:
        noise = torch.randn(z.shape, generator=g)
        t = torch.full((len(z),), tv)
        out[tv] = tuple(F.mse_loss(pred, noise).item() for pred in predict(train_sched.add_noise(z, noise, t), t))
    return out


@torch.no_grad()
def caption_reliance(pipe, train_sched, images: np.ndarray, captions: list[str], seed: int = 0) -> dict:
    """{t: (mse own caption, mse shuffled caption, mse empty caption)}"""
    x = to_tensor(images)
    z = torch.cat([pipe.vae.encode(x[i:i + 50]).latent_dist.mean for i in range(0, len(x), 50)])
    z = z * pipe.vae.config.scaling_factor

    def embed(texts):
        ids = pipe.tokenizer(texts, padding="max_length", max_length=pipe.tokenizer.model_max_length,
                             truncation=True, return_tensors="pt").input_ids
        return pipe.text_encoder(ids)[0]

    own = embed(captions)
    shuffled = torch.roll(own, 1, dims=0)  # neighbours come from other houses or other views
    empty = embed([""]).expand_as(own)
    return mse_by_timestep(train_sched, z, seed,
                           lambda noisy, t: (pipe.unet(noisy, t, h).sample for h in (own, shuffled, empty)))


@torch.no_grad()
def context_reliance(pipe, train_sched, images: np.ndarray, captions: list[str], seed: int = 0) -> dict:
    """{t: (mse own masked-image latents, mse another view's)} for an inpainting pipeline."""
    x = to_tensor(images)
    sf = pipe.vae.config.scaling_factor
    masks = torch.from_numpy(random_masks(np.random.default_rng(seed), len(x), x.shape[2], x.shape[3], 0.0))
    z = torch.cat([pipe.vae.encode(x[i:i + 50]).latent_dist.mean for i in range(0, len(x), 50)]) * sf
    mz = torch.cat([pipe.vae.encode((x * (masks < 0.5))[i:i + 50]).latent_dist.mean
                    for i in range(0, len(x), 50)]) * sf
    other = torch.cat([pipe.vae.encode((torch.roll(x, 1, 0) * (masks < 0.5))[i:i + 50]).latent_dist.mean
                       for i in range(0, len(x), 50)]) * sf
    small = F.interpolate(masks, size=z.shape[-2:])
    ids = pipe.tokenizer(captions, padding="max_length", max_length=pipe.tokenizer.model_max_length,
                         truncation=True, return_tensors="pt").input_ids
    h = pipe.text_encoder(ids)[0]
    return mse_by_timestep(train_sched, z, seed, lambda noisy, t: (
        pipe.unet(torch.cat([noisy, small, m], 1), t, h).sample for m in (mz, other)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="*", default=["models/tiny-sd/text2img"])
    ap.add_argument("--inpaint", nargs="*", default=[])
    ap.add_argument("--encoder", default="models/tiny-clip")
    ap.add_argument("--config", default="tools/configs/pretrain_sd.yaml")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--guidance", type=float, nargs="+", default=[4.0, 7.5])
    ap.add_argument("--fid-samples", type=int, default=96)
    ap.add_argument("--fid-steps", type=int, nargs="+", default=[6, 20])
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from diffusers import DDPMScheduler, StableDiffusionInpaintPipeline, StableDiffusionPipeline
    from PIL import Image

    generic, heldout = load_corpus(args.config)
    print(f"machine: {platform.processor() or platform.machine()}, torch threads {args.threads}, "
          f"Python {platform.python_version()}, torch {torch.__version__}")

    enc = ClipEncoder(args.encoder, batch_size=64)
    d = enc.feature_dim
    labels = np.array([caption_room(str(c)) for c in generic["captions"]])
    keep = np.flatnonzero(labels >= 0)
    split = int(0.75 * len(keep))
    tr, te = keep[:split], keep[split:]
    feats = enc.encode(generic["images"][keep])[:, :d]
    ftr, fte = feats[:split], feats[split:]
    h_labels = np.array([caption_room(str(c)) for c in heldout["captions"]])
    h_keep = np.flatnonzero(h_labels >= 0)
    fh = enc.encode(heldout["images"][h_keep])[:, :d]
    judge = fit_probe(ftr, labels[tr])
    judge_generic = float((judge(fte).argmax(1) == labels[te]).mean())
    judge_target = float((judge(fh).argmax(1) == h_labels[h_keep]).mean())
    print(f"judge: probe on {args.encoder} features, fitted on {len(tr)} generic-corpus images "
          f"({len(generic['images']) - len(keep)} without a room in the caption left out); accuracy "
          f"{100 * judge_generic:.1f}% on {len(te)} held-out corpus images, {100 * judge_target:.1f}% on "
          f"{len(h_keep)} target-domain views; chance {100 / len(ROOM_TYPES):.1f}%")

    prompts = [f"a photo of a {r}" for r in ROOM_TYPES]
    extractor = EncoderExtractor(enc)
    n_fid = args.fid_samples
    fid_prompts = [str(c) for c in heldout["captions"][:n_fid]]
    real = {"target views": extractor(heldout["images"][:n_fid]),
            "generic views": extractor(generic["images"][-n_fid:])}
    def reliance(cls, model, measure, header):
        """Load a pipeline folder and print one reliance measure (its first two columns' ratio)."""
        pipe = cls.from_pretrained(model, dtype=torch.float32)
        pipe.set_progress_bar_config(disable=True)
        rel = measure(pipe, DDPMScheduler.from_config(pipe.scheduler.config), heldout["images"],
                      [str(c) for c in heldout["captions"]])
        print(f"\n{model}\n  {header}")
        for tv, mse in rel.items():
            print(f"    t={tv:4d}: " + " / ".join(f"{v:.5f}" for v in mse) + f" ({mse[1] / mse[0]:.3f})")
        return pipe

    W, H = heldout["images"].shape[2], heldout["images"].shape[1]
    for model in args.models:
        pipe = reliance(StableDiffusionPipeline, model, caption_reliance,
                        "epsilon MSE on target views, t: own caption / shuffled / empty (shuffled / own)")
        kitchen = "a photo of a kitchen with a stove"
        corr = seed_colour(pipe, args.seeds * 3, H, W, prompt=kitchen)
        print(f"  seed colour: correlation of sample and initial-noise channel means over {args.seeds * 3} seeds "
              f"of '{kitchen}' {np.round(corr, 2).tolist()}; epsilon's slope on the noise's channel means at "
              f"t=999 {noise_mean_slope(pipe, kitchen, H, W):.3f}")
        for gs in args.guidance:
            t0 = time.perf_counter()
            correct, predicted = 0, np.zeros(len(ROOM_TYPES), int)
            for r, prompt in enumerate(prompts):
                gens = [torch.Generator().manual_seed(s) for s in range(args.seeds)]
                imgs = pipe([prompt] * args.seeds, height=H, width=W, num_inference_steps=args.steps,
                            guidance_scale=gs, generator=gens, output_type="np").images
                pred = judge(enc.encode((imgs * 255).round().astype(np.uint8))[:, :d]).argmax(1)
                predicted += np.bincount(pred, minlength=len(ROOM_TYPES))
                correct += int((pred == r).sum())
            n = args.seeds * len(prompts)
            print(f"  guidance {gs}: prompt following {100 * correct / n:.1f}% of {n} samples (chance "
                  f"{100 / len(ROOM_TYPES):.1f}%); samples per predicted room "
                  f"{predicted.tolist()}; {time.perf_counter() - t0:.0f} s")
        for steps in args.fid_steps:
            imgs = []
            for i in range(0, n_fid, 16):
                gens = [torch.Generator().manual_seed(s) for s in range(i, min(i + 16, n_fid))]
                imgs.append(pipe(fid_prompts[i:i + 16], height=H, width=W, num_inference_steps=steps,
                                 guidance_scale=4.0, generator=gens, output_type="np").images)
            f = extractor((np.concatenate(imgs) * 255).round().astype(np.uint8))
            print(f"  FID[{extractor.name}] of {n_fid} samples ({steps} steps, guidance 4) to "
                  + ", ".join(f"{k} {frechet_distance(f, v):.2f}" for k, v in real.items()))

    for model in args.inpaint:
        pipe = reliance(StableDiffusionInpaintPipeline, model, context_reliance, "epsilon MSE on target views "
                        "with random masks, t: own masked-image latents / another view's (ratio)")
        captions = [str(c) for c in heldout["captions"]]
        kept_l1 = sampling_context(pipe, heldout["images"], captions)
        view = Image.fromarray(heldout["images"][0])
        mask = Image.fromarray(np.where(centre_mask(H, W), 0, 255).astype(np.uint8))
        corr = seed_colour(pipe, args.seeds * 3, H, W, prompt=captions[0], image=view, mask_image=mask)
        slope = noise_mean_slope(pipe, captions[0], H, W, extra=masked_latents(pipe, heldout["images"][0]))
        print(f"  sampling, centre kept: kept-region L1 {kept_l1:.3f} (on [0, 1], 16 views, no paste-back); "
              f"correlation of sample and initial-noise channel means over {args.seeds * 3} seeds "
              f"{np.round(corr, 2).tolist()}; epsilon's slope on the noise's channel means at t=999 {slope:.3f}")


def centre_mask(H: int, W: int) -> np.ndarray:
    """True where the centre is kept (the inpainting masking strategy's default region)."""
    keep = np.zeros((H, W), bool)
    keep[H // 4: 3 * H // 4, W // 4: 3 * W // 4] = True
    return keep


@torch.no_grad()
def sampling_context(pipe, images: np.ndarray, captions: list[str]) -> float:
    """Kept-region L1 of 16 held-out views inpainted around their kept centre, without paste-back."""
    from PIL import Image

    H, W = images.shape[1:3]
    keep = centre_mask(H, W)
    mask = Image.fromarray(np.where(keep, 0, 255).astype(np.uint8))
    return float(np.mean([np.abs(pipe(captions[i], image=Image.fromarray(images[i]), mask_image=mask, height=H,
                                      width=W, num_inference_steps=6, guidance_scale=4.0,
                                      generator=torch.Generator().manual_seed(0), output_type="np").images[0][keep]
                                 - images[i][keep] / 255).mean() for i in range(16)]))


@torch.no_grad()
def seed_colour(pipe, n_seeds: int, H: int, W: int, **call) -> np.ndarray:
    """Per latent channel, over `n_seeds` seeds of one call (6 Euler-a steps, guidance 4): the
    correlation of the sample's mean with the initial noise's mean. Near 1: the seed, not the prompt
    or the kept context, sets the colour."""
    lat_shape = (pipe.vae.config.latent_channels, H // pipe.vae_scale_factor, W // pipe.vae_scale_factor)
    noise_means = np.stack([torch.randn((1, *lat_shape), generator=torch.Generator().manual_seed(s))[0].mean((1, 2))
                            for s in range(n_seeds)])  # the pipeline's initial latents for that seed
    sample_means = np.stack([pipe(**call, height=H, width=W, num_inference_steps=6, guidance_scale=4.0,
                                  generator=torch.Generator().manual_seed(s), output_type="latent"
                                  ).images[0].mean((1, 2)).numpy() for s in range(n_seeds)])
    return np.array([np.corrcoef(noise_means[:, c], sample_means[:, c])[0, 1] for c in range(lat_shape[0])])


@torch.no_grad()
def noise_mean_slope(pipe, prompt: str, H: int, W: int, extra: torch.Tensor | None = None, n: int = 64) -> float:
    """The cause behind seed_colour: at the sampler's first step (t = 999, pure noise), the regression
    slope of the predicted epsilon's channel means on the noise's channel means, over `n` noises. 1:
    the UNet removes the noise's means; 0: they stay in the sample. `extra`: an inpainting UNet's
    mask and masked-image latent channels."""
    from diffusers import EulerAncestralDiscreteScheduler

    sched = EulerAncestralDiscreteScheduler.from_config(pipe.scheduler.config)
    sched.set_timesteps(6)
    t = sched.timesteps[0]
    noise = torch.randn((n, pipe.vae.config.latent_channels, H // pipe.vae_scale_factor, W // pipe.vae_scale_factor),
                        generator=torch.Generator().manual_seed(0))
    x = sched.scale_model_input(noise * sched.init_noise_sigma, t)
    if extra is not None:
        x = torch.cat([x, extra.expand(n, -1, -1, -1)], 1)
    ids = pipe.tokenizer([prompt] * n, padding="max_length", max_length=pipe.tokenizer.model_max_length,
                         truncation=True, return_tensors="pt").input_ids
    eps_means = pipe.unet(x, t, pipe.text_encoder(ids)[0]).sample.mean((2, 3)).flatten()
    noise_means = noise.mean((2, 3)).flatten()
    return float((noise_means * eps_means).sum() / (noise_means * noise_means).sum())


def masked_latents(pipe, image: np.ndarray) -> torch.Tensor:
    """The inpainting UNet's 5 extra input channels for one view with its centre kept."""
    H, W = image.shape[:2]
    keep = torch.from_numpy(centre_mask(H, W)).float()[None, None]
    x = to_tensor(image[None]) * keep
    mz = pipe.vae.encode(x).latent_dist.mean * pipe.vae.config.scaling_factor
    return torch.cat([F.interpolate(1 - keep, size=mz.shape[-2:]), mz], 1)


if __name__ == "__main__":
    main()

"""Tiny offline instances of the Stable Diffusion 2.1-base / 2-inpainting component classes.

Same classes as the real checkpoints, built from configs (nothing is downloaded):
diffusers `AutoencoderKL` + `UNet2DConditionModel` (4 input channels for text-to-image, 9 for
inpainting), transformers `CLIPTextModel` + `CLIPTokenizer` (a byte-level BPE with CLIP's
pipeline, trained on the corpus captions), and a DDPM (training) / Euler ancestral (sampling) scheduler
with SD's scaled-linear betas and epsilon prediction. `save_pipeline` writes a folder that
`StableDiffusionPipeline.from_pretrained(dir)` / `StableDiffusionInpaintPipeline.from_pretrained(dir)`
load exactly as they load a downloaded stabilityai folder.

Sizes come from the `models` section of tools/configs/pretrain_sd.yaml (`merged`).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
from pathlib import Path

import torch

BOS, EOS = "<|startoftext|>", "<|endoftext|>"

CONFIG = Path(__file__).resolve().parent / "configs" / "pretrain_sd.yaml"


def merged(cfg: dict | None) -> dict:
    """The `models` section of tools/configs/pretrain_sd.yaml (models/tiny-sd's sizes), updated part
    by part with cfg (e.g. the tests' smaller sizes)."""
    import yaml

    out = yaml.safe_load(CONFIG.read_text())["models"]
    for k, v in (cfg or {}).items():
        out[k] = {**out[k], **v}
    return out


# ----------------------------------------------------------------------------- tokenizer

def train_tokenizer(captions, vocab_size: int = 1024, max_length: int = 32):
    """A CLIP-style byte-level BPE learned from captions, as a transformers CLIPTokenizer.

    CLIP's normaliser and pre-tokeniser split the captions into words; every byte-level character
    is in the vocabulary, and those seen ending a word also with "</w>"; then merges are learned
    the usual way, the most frequent adjacent pair first, until vocab_size. Ties go to the pair
    that sorts first: `tokenizers`' BpeTrainer breaks them in hash-map order and so gives another
    vocabulary in every process (huggingface/tokenizers#1794). transformers 5's CLIPTokenizer
    ignores vocab_file/merges_file arguments, so the vocabulary and merges are passed as objects
    and the result is saved/loaded with save/from_pretrained.
    """
    from collections import Counter

    from tokenizers import pre_tokenizers
    from transformers import CLIPTokenizer

    proto = CLIPTokenizer(model_max_length=max_length)  # CLIP's normaliser and pre-tokeniser
    norm, pre = proto.backend_tokenizer.normalizer, proto.backend_tokenizer.pre_tokenizer
    counts = Counter(w for c in captions for w, _ in pre.pre_tokenize_str(norm.normalize_str(c)) if w)
    words = Counter()
    for w, n in counts.items():
        words[(*w[:-1], w[-1] + "</w>")] += n
    vocab = [BOS, EOS] + sorted(pre_tokenizers.ByteLevel.alphabet())
    vocab += sorted({syms[-1] for syms in words})  # the word-final characters seen, as tokenizers does
    known, merges = set(vocab), []
    while len(vocab) < vocab_size:
        pairs = Counter()
        for syms, n in words.items():
            for pair in zip(syms, syms[1:]):
                pairs[pair] += n
        if not pairs:
            break
        a, b = min(pairs, key=lambda p: (-pairs[p], p))
        merges.append((a, b))
        if a + b not in known:
            known.add(a + b)
            vocab.append(a + b)
        words = Counter({_merge(syms, a, b): n for syms, n in words.items()})
    return CLIPTokenizer(vocab={t: i for i, t in enumerate(vocab)}, merges=merges, model_max_length=max_length)


def _merge(syms: tuple, a: str, b: str) -> tuple:
    out, i = [], 0
    while i < len(syms):
        if i + 1 < len(syms) and syms[i] == a and syms[i + 1] == b:
            out.append(a + b)
            i += 2
        else:
            out.append(syms[i])
            i += 1
    return tuple(out)


# ----------------------------------------------------------------------------- models

def build_vae(cfg: dict | None = None, scaling_factor: float = 1.0):
    from diffusers import AutoencoderKL

    c = merged({"vae": cfg or {}})["vae"]
    n = len(c["block_out_channels"])
    return AutoencoderKL(
        in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D",) * n,
        up_block_types=("UpDecoderBlock2D",) * n, block_out_channels=tuple(c["block_out_channels"]),
        layers_per_block=c["layers_per_block"], latent_channels=c["latent_channels"],
        norm_num_groups=c["norm_num_groups"], sample_size=128, scaling_factor=scaling_factor,
        mid_block_add_attention=c["mid_block_add_attention"],
    )


def build_text_encoder(cfg: dict | None = None, tokenizer=None):
    from transformers import CLIPTextConfig, CLIPTextModel

    c = merged({"text": cfg or {}})["text"]
    vocab = len(tokenizer) if tokenizer is not None else c["vocab_size"]
    ids = {"bos_token_id": tokenizer.bos_token_id, "eos_token_id": tokenizer.eos_token_id,
           "pad_token_id": tokenizer.pad_token_id} if tokenizer is not None else {"bos_token_id": 0, "eos_token_id": 1,
                                                                                  "pad_token_id": 1}
    config = CLIPTextConfig(vocab_size=vocab, hidden_size=c["hidden_size"], intermediate_size=c["intermediate_size"],
                            num_hidden_layers=c["num_hidden_layers"], num_attention_heads=c["num_attention_heads"],
                            max_position_embeddings=c["max_length"], hidden_act="gelu",
                            projection_dim=c["hidden_size"], **ids)
    return CLIPTextModel(config)


def build_unet(cfg: dict | None = None, cross_attention_dim: int = 128, in_channels: int = 4, latent_channels: int = 4):
    from diffusers import UNet2DConditionModel

    c = merged({"unet": cfg or {}})["unet"]
    return UNet2DConditionModel(
        sample_size=c["sample_size"], in_channels=in_channels, out_channels=latent_channels,
        down_block_types=tuple(c["down_block_types"]), up_block_types=tuple(c["up_block_types"]),
        block_out_channels=tuple(c["block_out_channels"]), layers_per_block=c["layers_per_block"],
        attention_head_dim=c["attention_head_dim"], cross_attention_dim=cross_attention_dim,
        norm_num_groups=c["norm_num_groups"], use_linear_projection=True,  # as SD 2.x
    )


def inpaint_unet_from(unet, extra_channels: int = 5):
    """SD-inpainting style UNet initialised from a text-to-image one.

    conv_in gets `extra_channels` more input channels (mask 1 + masked-image latents 4, after the
    noisy latents, the StableDiffusionInpaintPipeline order), zero-initialised, so the new UNet
    starts out computing exactly what the text-to-image one does.
    """
    from diffusers import UNet2DConditionModel

    config = dict(unet.config)
    config["in_channels"] = unet.config.in_channels + extra_channels
    new = UNet2DConditionModel.from_config(config)
    state = unet.state_dict()
    w = state["conv_in.weight"]
    state["conv_in.weight"] = torch.cat([w, w.new_zeros(w.shape[0], extra_channels, *w.shape[2:])], dim=1)
    new.load_state_dict(state)
    return new


def build_scheduler(cfg: dict | None = None, kind: str = "ddpm"):
    """kind "ddpm": the training scheduler; "ancestral": the pipelines' sampler. Measured on the
    committed models: deterministic samplers (DDIM, Euler, DPM-Solver) turn their imperfect
    low-noise predictions into tiled textures, while an ancestral sampler's fresh noise at every
    step gives smooth walls and floors, so the tiny pipelines ship Euler ancestral."""
    from diffusers import DDPMScheduler, EulerAncestralDiscreteScheduler

    c = merged({"scheduler": cfg or {}})["scheduler"]
    common = dict(num_train_timesteps=c["num_train_timesteps"], beta_start=c["beta_start"], beta_end=c["beta_end"],
                  beta_schedule=c["beta_schedule"], prediction_type=c["prediction_type"])
    if kind == "ddpm":
        return DDPMScheduler(**common, clip_sample=False)
    return EulerAncestralDiscreteScheduler(**common, steps_offset=1)


def build_tiny_components(cfg: dict | None = None, captions=None, tokenizer=None, inpainting: bool = False) -> dict:
    """Fresh (untrained) components with the configured shapes, keyed as in a pipeline folder."""
    c = merged(cfg)
    if tokenizer is None:
        tokenizer = train_tokenizer(captions or ["a photo of a kitchen with a stove"], c["text"]["vocab_size"],
                                    c["text"]["max_length"])
    text_encoder = build_text_encoder(c["text"], tokenizer)
    unet = build_unet(c["unet"], c["text"]["hidden_size"], latent_channels=c["vae"]["latent_channels"])
    if inpainting:
        unet = inpaint_unet_from(unet)
    return {"vae": build_vae(c["vae"]), "unet": unet, "text_encoder": text_encoder, "tokenizer": tokenizer,
            "scheduler": build_scheduler(c["scheduler"], "ancestral")}


def n_params(module) -> int:
    return sum(p.numel() for p in module.parameters())


# ----------------------------------------------------------------------------- folders

def save_pipeline(out_dir: str | Path, components: dict, inpainting: bool, dtype: torch.dtype = torch.float16) -> Path:
    """Write a diffusers pipeline folder atomically (temporary name, then rename).

    Weights are stored in `dtype` (safetensors); load with torch_dtype=torch.float32 on CPU.
    """
    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline

    out_dir = Path(out_dir)
    cls = StableDiffusionInpaintPipeline if inpainting else StableDiffusionPipeline
    models = {k: copy.deepcopy(components[k]).to(dtype) for k in ("vae", "unet", "text_encoder")}
    pipe = cls(**models, tokenizer=components["tokenizer"], scheduler=components["scheduler"],
               safety_checker=None, feature_extractor=None, requires_safety_checker=False)
    tmp = out_dir.with_name(out_dir.name + ".tmp")
    old = out_dir.with_name(out_dir.name + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    pipe.save_pretrained(tmp, safe_serialization=True)
    if out_dir.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(out_dir, old)
    os.replace(tmp, out_dir)
    shutil.rmtree(old, ignore_errors=True)
    return out_dir


__all__ = ["merged", "train_tokenizer", "build_vae", "build_text_encoder", "build_unet", "inpaint_unet_from",
           "build_scheduler", "build_tiny_components", "save_pipeline", "n_params"]

"""Resumable contrastive pre-training of the embedded default's image encoder (a tiny CLIP).

    python -m tools.pretrain_clip --config tools/configs/pretrain_clip.yaml --out models/tiny-clip

A transformers `CLIPModel` (the class of openai/clip-vit-base-patch16, so `ClipEncoder` loads both
through the same code) with a byte-level BPE `CLIPTokenizer` learned from the captions, trained
with CLIP's symmetric InfoNCE loss on the generic corpus of `tools.corpus` (other looks than the
target houses), plus, with `train.room_weight`, the zero-shot room read-out's cross-entropy at the
room each caption names (`clip_loss`; the room prompts are config.yaml's `features.zero_shot_classes`
for the world's room types, so training reads the rooms as the workflow does). Images go through
the saved `CLIPImageProcessor`: with `model.center_crop` (CLIP's own preprocessing) a shortest-edge
resize and centre crop, where training takes a random crop along the long side instead; without it
the whole view resized to the square input (the 4:3 view squashed, nothing cut off). Then CLIP's
mean/std; training adds random flips, random colour gains and channel permutations, and the colour
words are removed from the training captions (`strip_colours`), so that the features carry objects
and rooms rather than the corpus' colours; pairs with the same caption are all positives.

With `model.init_from` (a model folder) the run fine-tunes that model instead of a new one, with its
tokenizer; its patches may be re-cut to another `model.patch_size` (`resize_patches`), every other
model setting must be the folder's (models/tiny-clip/README.md: the chain of runs that made it).

The loop is `tools.training.run_phase`: a wall-clock budget turned into a fixed step count,
checkpoints in `work_dir`, resume on restart, EMA weights. The output folder holds the model
(`save_dtype` safetensors), processor, tokenizer, `metrics.json` (steps, loss, held-out
target-domain retrieval accuracy) and is loadable by `CLIPModel.from_pretrained(out)`.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # see tools/pretrain_sd.py

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
import yaml

from panogenpp.captions.world import ROOM_NOUN
from panogenpp.config import load_config
from panogenpp.devices import torch_dtype
from panogenpp.errors import PanogenError, exit_on_error
from panogenpp.features.encoders import class_prompts, image_embeds, text_embeds
from panogenpp.io import write_json
from panogenpp.seeding import derive_seed
from panogenpp.seeding import rng as make_rng
from panogenpp.world.layout import ROOM_TYPES

from . import corpus as C
from . import tiny_sd as tiny
from .training import ema_weights, log, run_phase


def build_model(mcfg: dict, tokenizer):
    from transformers import CLIPConfig, CLIPModel

    ids = {"bos_token_id": tokenizer.bos_token_id, "eos_token_id": tokenizer.eos_token_id,
           "pad_token_id": tokenizer.pad_token_id}
    cfg = CLIPConfig(
        text_config={**mcfg["text"], "vocab_size": len(tokenizer), "max_position_embeddings": mcfg["max_length"],
                     "hidden_act": "gelu", **ids},
        vision_config={**mcfg["vision"], "image_size": mcfg["image_size"], "patch_size": mcfg["patch_size"],
                       "hidden_act": "gelu"},
        projection_dim=mcfg["projection_dim"])
    return CLIPModel(cfg)


def resize_patches(model, patch_size: int):
    """The same CLIPModel with its vision tower cut into patch_size patches (FlexiViT's PI-resize): the
    new patch kernel w' solves B^T w' = w in the least-squares sense, where B resizes an old patch to
    the new size (bilinear, antialiased), so a patch shrunk to the new size embeds as the old patch
    did; the position embeddings' grid is resized bicubically (the class position kept)."""
    import copy

    from transformers import CLIPModel

    cfg = copy.deepcopy(model.config)
    old = cfg.vision_config.patch_size
    cfg.vision_config.patch_size = patch_size
    out = CLIPModel(cfg)
    sd = {k: v.float() for k, v in model.state_dict().items() if not k.endswith("position_ids")}
    key = "vision_model.embeddings.patch_embedding.weight"
    w = sd[key]
    eye = torch.eye(old * old).view(-1, 1, old, old)
    B = F.interpolate(eye, size=(patch_size, patch_size), mode="bilinear", antialias=True,
                      align_corners=False).view(old * old, -1).T  # (new^2, old^2)
    sd[key] = (torch.linalg.pinv(B.T) @ w.reshape(-1, old * old).T).T.reshape(*w.shape[:2], patch_size, patch_size)
    key = "vision_model.embeddings.position_embedding.weight"
    pos, g, G = sd[key], model.config.vision_config.image_size // old, cfg.vision_config.image_size // patch_size
    grid = F.interpolate(pos[1:].T.reshape(1, -1, g, g), size=(G, G), mode="bicubic", align_corners=False)
    sd[key] = torch.cat([pos[:1], grid.reshape(-1, G * G).T])
    missing, unexpected = out.load_state_dict(sd, strict=False)  # strict but for the position_ids buffer
    assert not unexpected and all(k.endswith("position_ids") for k in missing), (missing, unexpected)
    return out


def init_model(mcfg: dict, init_from: str):
    """The CLIPModel folder init_from, re-cut into mcfg's patch size; every other setting of the model
    section must be the folder's (a fine-tune changes the patches only)."""
    from transformers import CLIPModel

    model = CLIPModel.from_pretrained(init_from, dtype=torch.float32)
    v, t = model.config.vision_config, model.config.text_config
    have = {"image_size": v.image_size, "projection_dim": model.config.projection_dim,
            "max_length": t.max_position_embeddings,
            **{f"vision.{k}": getattr(v, k) for k in mcfg["vision"]},
            **{f"text.{k}": getattr(t, k) for k in mcfg["text"]}}
    want = {"image_size": mcfg["image_size"], "projection_dim": mcfg["projection_dim"],
            "max_length": mcfg["max_length"],
            **{f"vision.{k}": x for k, x in mcfg["vision"].items()},
            **{f"text.{k}": x for k, x in mcfg["text"].items()}}
    bad = [f"{k}: {want[k]} (the folder's: {have[k]})" for k in want if want[k] != have[k]]
    if bad:
        raise PanogenError(f"model.init_from {init_from}: model.{'; model.'.join(bad)}; "
                           "set them as the folder has them (only patch_size may differ)")
    return resize_patches(model, mcfg["patch_size"]) if v.patch_size != mcfg["patch_size"] else model


def build_processor(image_size: int, center_crop: bool = True):
    """CLIP's preprocessing (shortest edge to image_size, centre crop), or without center_crop the whole
    image resized to image_size x image_size: the centre crop of a 4:3 view cuts its outer eighths
    off, where objects beside the centre are (the room-type probe in benchmarks/RESULTS.md)."""
    from transformers import CLIPImageProcessorPil

    square = {"height": image_size, "width": image_size}
    return CLIPImageProcessorPil(size=square if not center_crop else {"shortest_edge": image_size},
                                 crop_size=square, do_center_crop=center_crop)


def save_folder(out: str | Path, model, processor, tokenizer) -> None:
    """A folder that `CLIPModel`, `AutoImageProcessor` and `AutoTokenizer.from_pretrained` load."""
    model.save_pretrained(out)
    processor.save_pretrained(out)
    tokenizer.save_pretrained(out)


def uncropped(processor, images: np.ndarray, batch: int = 500) -> torch.Tensor:
    """Images resized like the processor does, not cropped nor normalised: float16 (N, 3, S, L) in [0, 1]
    (L = S without centre crop)."""
    out = []
    for i in range(0, len(images), batch):
        px = processor(images=list(images[i:i + batch]), do_center_crop=False, do_normalize=False,
                       return_tensors="pt")["pixel_values"]
        out.append(px.half())
    return torch.cat(out)


def normalise(processor, x: torch.Tensor) -> torch.Tensor:
    mean = torch.tensor(processor.image_mean).view(1, 3, 1, 1)
    std = torch.tensor(processor.image_std).view(1, 3, 1, 1)
    return (x - mean) / std


def clip_loss(model, pixel_values, input_ids, attention_mask, rooms=None, room_prompts=None,
              room_weight: float = 0.0) -> torch.Tensor:
    """CLIP's symmetric cross-entropy over the batch's image-text similarity matrix. Captions repeat
    in this corpus ("a photo of a corner of a bathroom"), so every pair with the same caption is a
    positive (the target spreads evenly over them) instead of a false negative.

    With `room_weight` > 0, plus that weight times the cross-entropy of each image against the room
    prompts (`room_prompts`: tokenised "a photo of a kitchen", ... in `ROOM_TYPES` order) at the room
    its caption names (`rooms`, -1 for none): the zero-shot read-out trained as it is used. In-batch
    negatives mostly differ in objects, so without it the room is one cue among many."""
    img = F.normalize(image_embeds(model, pixel_values), dim=-1)
    txt = F.normalize(text_embeds(model, input_ids, attention_mask), dim=-1)
    scale = model.logit_scale.exp().clamp(max=100)
    logits = scale * img @ txt.T
    same = (input_ids[:, None] == input_ids[None]).all(-1).float()
    target = same / same.sum(1, keepdim=True)
    loss = (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target)) / 2
    if room_weight <= 0 or not (keep := rooms >= 0).any():
        return loss
    room_txt = F.normalize(text_embeds(model, *room_prompts), dim=-1)
    return loss + room_weight * F.cross_entropy(scale * img[keep] @ room_txt.T, rooms[keep])


def caption_rooms(captions: list[str]) -> np.ndarray:
    """Index into `ROOM_TYPES` of the one room each caption names, -1 where it names none or several."""
    nouns = [re.compile(rf"\b{ROOM_NOUN.get(r, r)}\b") for r in ROOM_TYPES]
    hits = [[i for i, n in enumerate(nouns) if n.search(c)] for c in captions]
    return np.array([h[0] if len(h) == 1 else -1 for h in hits], dtype=np.int64)


COLOUR_WORDS = re.compile(r"\b(dark grey|dark red|black|white|grey|brown|beige|orange|yellow|pink|red|green|blue|"
                          r"purple) ")


def strip_colours(caption: str) -> str:
    """The caption without the colour words of `panogenpp.captions.world.colour_name`: in the generic
    corpus colour is the easiest cue to match and says nothing about rooms or objects."""
    return COLOUR_WORDS.sub("", caption)


@torch.no_grad()
def retrieval(model, processor, tokenizer, images: np.ndarray, captions: list[str]) -> dict:
    """Top-1 image->caption retrieval among distinct captions, and the fraction whose best caption
    names the right room (all on held-out target-domain views)."""
    model.eval()
    px = processor(images=list(images), return_tensors="pt")["pixel_values"]
    uniq = sorted(set(captions))
    tok = tokenizer(uniq, padding=True, truncation=True, return_tensors="pt")
    img = F.normalize(image_embeds(model, px), dim=-1)
    txt = F.normalize(text_embeds(model, tok.input_ids, tok.attention_mask), dim=-1)
    best = (img @ txt.T).argmax(1).numpy()
    truth = np.array([uniq.index(c) for c in captions])
    return {"heldout_top1_caption": round(float((best == truth).mean()), 4),
            "heldout_distinct_captions": len(uniq), "chance": round(1 / len(uniq), 4)}


def n_params(m) -> int:
    return sum(p.numel() for p in m.parameters())


def room_prompts() -> list[str]:
    """The zero-shot prompts of the world's room types, as the workflow reads them (config.yaml's features)."""
    features = load_config()["features"]
    return class_prompts([features["zero_shot_classes"][r] for r in ROOM_TYPES], features["prompt"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.pretrain_clip", description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="tools/configs/pretrain_clip.yaml")
    ap.add_argument("--out", default="models/tiny-clip")
    ap.add_argument("--smoke", action="store_true", help="a few steps on a corpus slice, in a scratch work dir")
    ap.add_argument("--device", default="cpu", help="cpu, cuda, ... (batches are drawn and augmented on the CPU)")
    args = ap.parse_args(argv)
    cfg = yaml.safe_load(Path(args.config).read_text())
    tc, mc, cc = cfg["train"], cfg["model"], cfg["corpus"]
    if args.smoke:
        cfg["work_dir"] = str(Path(cfg["work_dir"]) / "smoke")
        tc.update(max_steps=3, minutes=0.3, warmup_steps=2)
    torch.set_num_threads(int(cfg["threads"]))
    seed = cfg["seed"]
    work, out = Path(cfg["work_dir"]), Path(args.out)
    work.mkdir(parents=True, exist_ok=True)
    generic, heldout = C.corpus_from_config(cc, "generic"), C.corpus_from_config(cc, "heldout")
    overlap = set(map(str, generic["scans"])) & set(map(str, heldout["scans"]))
    assert not overlap, f"held-out scans leak into the corpus: {sorted(overlap)[:3]}"
    images, captions = generic["images"], [str(c) for c in generic["captions"]]
    if args.smoke:
        images, captions = images[:256], captions[:256]

    from transformers import CLIPTokenizer

    init = mc["init_from"]
    if init and not (Path(init) / "config.json").is_file():
        raise PanogenError(f"{args.config}: model.init_from {init} is not a model folder; make it first "
                           "(python -m tools.pretrain_clip --config <its config> --out " + init + "; "
                           "models/tiny-clip/README.md names the commits that hold the committed chain)")
    tok_dir = Path(init) if init else work / "tokenizer"  # a fine-tune keeps its model's tokenizer
    if not init and (not (tok_dir / "tokenizer.json").is_file() or not (work / "clip.pt").is_file()):
        # learned anew with the run: a resumed run keeps the one its weights know
        tiny.train_tokenizer(captions, mc["vocab_size"], mc["max_length"]).save_pretrained(tok_dir)
    tokenizer = CLIPTokenizer.from_pretrained(tok_dir, model_max_length=mc["max_length"])
    train_captions = [strip_colours(c) for c in captions] if tc["strip_colours"] else captions
    enc = tokenizer(train_captions, padding="max_length", max_length=mc["max_length"],
                    truncation=True, return_tensors="pt")
    processor = build_processor(mc["image_size"], mc["center_crop"])
    t0 = time.time()
    pixels = uncropped(processor, images)  # (N, 3, S, L): random crops along L at train time (none if L = S)
    log(f"corpus: {len(images)} images {tuple(pixels.shape[1:])}, {len(heldout['images'])} held-out; "
        f"preprocessed in {time.time() - t0:.0f} s")
    torch.manual_seed(derive_seed(seed, "clip_init") % (2**63))
    dev = torch.device(args.device)
    model = (init_model(mc, init) if init else build_model(mc, tokenizer)).to(dev)
    ids, att = enc.input_ids.to(dev), enc.attention_mask.to(dev)
    room_weight = float(tc["room_weight"])
    rooms = torch.from_numpy(caption_rooms(captions)).to(dev)
    prompts = tokenizer(room_prompts(), padding=True, return_tensors="pt")
    room_tokens = (prompts.input_ids.to(dev), prompts.attention_mask.to(dev))
    S, (h, w) = mc["image_size"], pixels.shape[2:]
    N = len(images)

    def step_fn(step):
        r = make_rng(seed, "clip", step)
        idx = r.integers(N, size=tc["batch_size"])
        ys, xs = r.integers(0, h - S + 1, size=len(idx)), r.integers(0, w - S + 1, size=len(idx))
        x = torch.stack([pixels[i, :, y:y + S, c:c + S] for i, y, c in zip(idx, ys, xs)]).float()
        flip = torch.from_numpy(r.uniform(size=len(idx)) < 0.5)
        x[flip] = x[flip].flip(-1)
        g = tc["color_gain"]
        gain = torch.from_numpy(r.uniform(1 - g, 1 + g, size=(len(idx), 3, 1, 1)) *
                                r.uniform(1 - g, 1 + g, size=(len(idx), 1, 1, 1))).float()
        x = (x * gain).clamp(0, 1)
        shuffle = np.flatnonzero(r.uniform(size=len(idx)) < tc["channel_shuffle"])
        for i in shuffle:  # colour carries no room semantics: permute the RGB channels
            x[i] = x[i, torch.from_numpy(r.permutation(3))]
        x = normalise(processor, x)
        model.train()
        loss = clip_loss(model, x.to(dev), ids[idx], att[idx], rooms[idx], room_tokens, room_weight)
        return loss, {}

    decay = [p for n, p in model.named_parameters() if p.ndim >= 2 and "embedding" not in n]
    no_decay = [p for n, p in model.named_parameters() if not (p.ndim >= 2 and "embedding" not in n)]
    groups = [{"params": decay, "lr": tc["lr"], "weight_decay": tc["weight_decay"]},
              {"params": no_decay, "lr": tc["lr"], "weight_decay": 0.0}]
    summary = run_phase("clip", tc, cfg, "model", work, {"clip": model}, groups, step_fn, ema_modules={"clip": model})
    model.load_state_dict(ema_weights(work, "clip")["clip"])
    model.eval().requires_grad_(False).cpu()  # saved and measured on the CPU, where ClipEncoder loads it

    save_dtype = torch_dtype(tc["save_dtype"])
    saved = model.to(save_dtype)
    out.mkdir(parents=True, exist_ok=True)
    save_folder(out, saved, processor, tokenizer)
    from transformers import CLIPModel

    reloaded = CLIPModel.from_pretrained(out, dtype=torch.float32).eval()  # what ClipEncoder will see
    model = model.float()
    hx = heldout["images"]
    with torch.no_grad():
        px = processor(images=list(hx[:64]), return_tensors="pt")["pixel_values"]
        a = F.normalize(image_embeds(model, px), dim=-1)
        b = F.normalize(image_embeds(reloaded, px), dim=-1)
    metrics = {"params": {"vision": n_params(reloaded.vision_model) + n_params(reloaded.visual_projection),
                          "text": n_params(reloaded.text_model) + n_params(reloaded.text_projection),
                          "total": n_params(reloaded)},
               "corpus": {"generic_images": int(N), "generic_families": cc["generic"]["families"],
                          "heldout_target_views": int(len(hx)), "vocab_size": len(tokenizer)},
               "train": {**summary, "batch_size": tc["batch_size"], "threads": cfg["threads"]},
               "logit_scale": round(float(reloaded.logit_scale.detach().exp()), 3),
               f"{tc['save_dtype']}_vs_fp32_min_cosine": round(float((a * b).sum(1).min()), 6),
               **retrieval(reloaded, processor, tokenizer, hx, [str(c) for c in heldout["captions"]]),
               "size_mb": round(sum(p.stat().st_size for p in out.glob("*.safetensors")) / 2**20, 2)}
    write_json(out / "metrics.json", metrics, indent=2)
    log(f"wrote {out}: {json.dumps(metrics)}")
    return 0


if __name__ == "__main__":
    sys.exit(exit_on_error(main))

"""Environment generation (Section 3.3): new panoramas by masked inpainting or recursive outpainting.

Inpainting setting: every one of the 36 views gets a mask from the configured strategy (PRM keeps a
centre crop, Table 4) and its caption as prompt, through the (adapted) inpainting pipeline.

Outpainting setting: view 12 (horizon, heading 0) from the (adapted) text-to-image model with its
caption; then the window moves right along the horizon (view i -> i+1), and from each horizon
view up (i+12) and down (i-12), the target view's caption the prompt. config.yaml's canvas is
PanoGen's (`shift`, its image_outpainting.py): the source slid across by the kept share, the rest
white and masked; `reproject` sees the source from the target camera (a pure rotation) and keeps
its half next to the source. With `loop_closure`, the last horizon view (23) is conditioned on
both neighbours (22 and 12), which PanoGen's order does not.

`paste_back` false keeps each view as the pipeline drew it, kept band included (PanoGen saves its
pipeline's output); true puts the kept pixels back exactly (the inpainting set's PRM crop).
A set may set its own canvas, loop closure, paste_back, schedulers and base models
(panogenpp.experiments.set_settings): PanoGen and PanoGen++ outpainting both follow PanoGen's
procedure (the paper's Fig. 2) and differ by the adapters and, at full size, the base inpainting
model; the `reproject` extra set is PanoGen++ outpainting with reprojected canvases.

The pipelines draw at `generate.frame` (the frame the models were trained and adapted at: SD
2.1-base's 512 x 512 in configs/real.yaml), and every view is resized to the views' size after;
PRM's kept centre crop is then 128 x 128 of the 512 frame, as the paper states. A view read from
the views folder is resized to the frame first; inpainting's paste_back puts the kept pixels back at
the view size (exactly the original's), outpainting's reprojection runs at the view size, whose
pixels are square, and its canvas is resized to the frame. A frame of the views' size (null)
resizes nothing. The features of a generated set see each view resized back to the frame
(panogenpp.features.extract), as PanoGen's CLIP saw its 512 x 512 outputs whole.

Throughput and resume: a job loads its models once and generates a shard (a scan) in fixed groups
of panoramas, batching views across the group; every random draw is seeded from (seed, setting,
scan, viewpoint, view), and groups have a fixed composition, so a killed job that is restarted skips
finished panoramas and writes byte-identical files.

Sets of one setting share their random draws (common random numbers): PanoGen and PanoGen++
outpainting start from the same noise, so their difference is their adapters' (and base models')
and not the seed's.
Measured on the embedded default: two seeds of one set are about 8 FID apart on 16 panoramas.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from .. import geometry
from ..captions.jsonl import recaption_hint
from ..diffusion.pipelines import load_pipeline
from ..errors import PanogenError, read_json, rebuild_command
from ..io import atomic_dir, commit_dir, partial_dir, partial_path, progress_bar, run_fingerprint
from ..masks import make_mask
from ..seeding import derive_seed, rng
from ..views import bilinear, read_views, rebuild_views

SETTINGS = ("inpaint", "outpaint")
FIRST_VIEW = 12


@dataclass
class Panorama:
    scan: str
    viewpoint: str
    captions: list[str]  # 36, by view index
    views: np.ndarray | None = None  # (36, H, W, 3) originals; needed by the inpainting setting


# ----------------------------------------------------------------------------- canvases

def reproject(src: np.ndarray, src_ix: int, dst_ix: int, vfov: float) -> tuple[np.ndarray, np.ndarray]:
    """A source view seen from the target view's camera (pure rotation): (image, valid mask)."""
    H, W = src.shape[:2]
    hd, ed = geometry.view_angles(dst_ix)
    hs, es = geometry.view_angles(src_ix)
    dirs = geometry.perspective_rays(float(hd), float(ed), W, H, vfov).reshape(-1, 3)
    xn, yn, valid = geometry.project_to_view(dirs, float(hs), float(es), W, H, vfov)
    col, row = geometry.normalised_to_pixel(xn, yn, W, H)
    img = bilinear(src.astype(np.float64), np.where(valid, col, 0), np.where(valid, row, 0))
    img[~valid] = 0
    return img.reshape(H, W, 3), valid.reshape(H, W)


def outpaint_canvas(sources: list[tuple[np.ndarray, int, str]], dst_ix: int, vfov: float,
                    keep: float, canvas: str) -> tuple[np.ndarray, np.ndarray]:
    """Canvas and mask (1 = generate) for a target view from its source view(s).

    sources: (image, view index, side of the target it borders: left/right/top/bottom); each keeps
    a `keep` share of the canvas on its side (split between two sources when the loop is closed).
    canvas "reproject": that band holds the source seen from the target camera, the rest black.
    canvas "shift" (PanoGen's): the source's far band moved across, as if the camera slid by the
    rest of the frame (the source's right half becomes the canvas's left half), the rest white."""
    H, W = sources[0][0].shape[:2]
    out = np.full((H, W, 3), 255 if canvas == "shift" else 0, np.uint8)
    kept = np.zeros((H, W), bool)
    share = keep / len(sources)
    cols, rows = np.arange(W)[None, :] + 0.5, np.arange(H)[:, None] + 0.5
    for img, ix, side in sources:
        if canvas == "shift":
            n = int(round(share * (H if side in ("top", "bottom") else W)))
            src = {"left": (slice(None), slice(W - n, W)), "right": (slice(None), slice(0, n)),
                   "top": (slice(H - n, H), slice(None)), "bottom": (slice(0, n), slice(None))}[side]
            dst = {"left": (slice(None), slice(0, n)), "right": (slice(None), slice(W - n, W)),
                   "top": (slice(0, n), slice(None)), "bottom": (slice(H - n, H), slice(None))}[side]
            free = ~kept[dst]
            out[dst][free] = img[src][free]
            kept[dst] = True
            continue
        if canvas != "reproject":
            raise PanogenError(f"generate.canvas: {canvas!r}, expected reproject or shift")
        warped, valid = reproject(img, ix, dst_ix, vfov)
        band = {"left": cols < share * W, "right": cols > (1 - share) * W,
                "top": rows < share * H, "bottom": rows > (1 - share) * H}[side]
        take = valid & np.broadcast_to(band, (H, W)) & ~kept
        out[take] = np.clip(warped[take] + 0.5, 0, 255).astype(np.uint8)
        kept |= take
    return out, (~kept).astype(np.float32)


def outpaint_order(loop_closure: bool) -> list[tuple[int, list[tuple[int, str]]]]:
    """(target view, [(source view, side)]) in generation order, after view 12."""
    steps = []
    for k in range(1, 12):
        dst = FIRST_VIEW + k
        src = [(dst - 1, "left")]
        if loop_closure and k == 11:
            src.append((FIRST_VIEW, "right"))
        steps.append((dst, src))
    for h in range(12, 24):
        steps.append((h + 12, [(h, "bottom")]))  # up: the horizon view lies below it
        steps.append((h - 12, [(h, "top")]))  # down: the horizon view lies above it
    return steps


def resize(img: np.ndarray, size: tuple[int, int], nearest: bool = False) -> np.ndarray:
    """An image (uint8 H x W x 3, bicubic) or a mask (float H x W, nearest) at size (width, height);
    itself when it already is."""
    if (img.shape[1], img.shape[0]) == tuple(size):
        return img
    if nearest:
        return np.asarray(Image.fromarray(img).resize(size, Image.NEAREST))
    return np.asarray(Image.fromarray(img).resize(size, Image.BICUBIC))


def paste_back(generated: np.ndarray, original: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The generated image where the mask is 1, the original's pixels where it is 0."""
    return np.where(mask[..., None] > 0.5, generated, original)


# ----------------------------------------------------------------------------- generator

class EnvironmentGenerator:
    """One environment set (e.g. PanoGen++ inpainting): models loaded once, then panoramas in groups."""

    def __init__(self, name: str, setting: str, diffusion: dict, adapters: dict | None, gcfg: dict,
                 views_cfg: dict, seed: int):
        self.name, self.setting, self.seed = name, setting, seed
        self.cfg, self.vfov = gcfg, math.radians(views_cfg["vfov"])
        self.view_size = (views_cfg["width"], views_cfg["height"])
        self.width, self.height = tuple(gcfg["frame"] or self.view_size)  # what the pipelines draw
        kw = dict(device=diffusion["device"], dtype=diffusion["dtype"], attention=diffusion["attention"],
                  vae_slicing=diffusion["vae_slicing"])
        self.inpaint = load_pipeline(diffusion["inpaint"], True, **kw)
        self.models = {"inpaint": diffusion["inpaint"]}
        self.adapters = adapters or {}
        if "inpaint" in self.adapters:
            _load_adapter(self.inpaint, self.adapters["inpaint"], "inpaint", diffusion["inpaint"])
        self.text2img = None
        if setting == "outpaint":
            self.text2img = load_pipeline(diffusion["text2img"], False, **kw)
            self.models["text2img"] = diffusion["text2img"]
            if "text2img" in self.adapters:
                _load_adapter(self.text2img, self.adapters["text2img"], "text2img", diffusion["text2img"])
        self.schedulers = {}  # the class each pipeline samples with (the model's own unless configured)
        for kind, pipe in (("inpaint", self.inpaint), ("text2img", self.text2img)):
            if pipe is not None:
                if gcfg["schedulers"][kind] is not None:
                    pipe.scheduler = _scheduler(gcfg["schedulers"][kind], pipe.scheduler.config, name, kind)
                self.schedulers[kind] = type(pipe.scheduler).__name__

    def _gen(self, key: tuple) -> torch.Generator:
        return torch.Generator().manual_seed(derive_seed(self.seed, "generate", self.setting, *key))

    def _run(self, pipe, prompts, keys, **images) -> list[np.ndarray]:
        out = []
        bs = self.cfg["batch_size"]
        for s in range(0, len(prompts), bs):
            batch = {k: v[s:s + bs] for k, v in images.items()}
            res = pipe(prompt=prompts[s:s + bs], height=self.height, width=self.width,
                       num_inference_steps=self.cfg["steps"], guidance_scale=self.cfg["guidance_scale"],
                       generator=[self._gen(k) for k in keys[s:s + bs]], output_type="np", **batch).images
            out += [np.clip(np.rint(r * 255), 0, 255).astype(np.uint8) for r in res]
        return out

    def inpaint_batch(self, items) -> list[np.ndarray]:
        """items: (key, prompt, image uint8, mask float 1=generate), at the frame."""
        return self._run(self.inpaint, [i[1] for i in items], [i[0] for i in items],
                         image=[Image.fromarray(i[2]) for i in items],
                         mask_image=[Image.fromarray((i[3] * 255).astype(np.uint8), "L") for i in items])

    def generate(self, group: list[Panorama]) -> list[np.ndarray]:
        """The 36 generated views (36, H, W, 3) of each panorama of a group, at the views' size."""
        frame, view = (self.width, self.height), self.view_size
        if self.setting == "inpaint":
            items, masks = [], []
            for p in group:
                for ix in range(geometry.N_VIEWS):
                    key = (p.scan, p.viewpoint, ix)
                    g = rng(self.seed, "generate", self.setting, "mask", *key)
                    m = make_mask(self.cfg["mask_strategy"], self.height, self.width, g)
                    items.append((key, p.captions[ix], resize(p.views[ix], frame), m))
                    masks.append((p.views[ix], resize(m, view, nearest=True)))
            flat = [resize(o, view) for o in self.inpaint_batch(items)]
            if self.cfg["paste_back"]:  # the kept pixels exactly as the original has them
                flat = [paste_back(o, original, m) for o, (original, m) in zip(flat, masks)]
            return [np.stack(flat[i * 36:(i + 1) * 36]) for i in range(len(group))]
        views = [[None] * geometry.N_VIEWS for _ in group]  # at the frame until the end
        first = self._run(self.text2img, [p.captions[FIRST_VIEW] for p in group],
                          [(p.scan, p.viewpoint, FIRST_VIEW) for p in group])
        for v, img in zip(views, first):
            v[FIRST_VIEW] = img
        steps = outpaint_order(self.cfg["loop_closure"])
        horizon, vertical = steps[:11], steps[11:]
        for dst, srcs in horizon:  # sequential along the horizon, batched across the group
            self._outpaint_step(group, views, [(dst, srcs)])
        self._outpaint_step(group, views, vertical)  # all up/down views at once
        return [np.stack([resize(img, view) for img in v]) for v in views]

    def _outpaint_step(self, group, views, targets) -> None:
        frame, view = (self.width, self.height), self.view_size
        # PanoGen's shift moves the frame's pixels; a reprojection needs the view's square pixels
        at = view if self.cfg["canvas"] == "reproject" else frame
        items, where = [], []
        for gi, p in enumerate(group):
            for dst, srcs in targets:
                canvas, mask = outpaint_canvas([(resize(views[gi][s], at), s, side) for s, side in srcs], dst,
                                               self.vfov, self.cfg["keep"], self.cfg["canvas"])
                items.append(((p.scan, p.viewpoint, dst), p.captions[dst], resize(canvas, frame),
                              resize(mask, frame, nearest=True)))
                where.append((gi, dst))
        for (gi, dst), img, item in zip(where, self.inpaint_batch(items), items):  # the canvas's kept band back
            views[gi][dst] = paste_back(img, item[2], item[3]) if self.cfg["paste_back"] else img

    def describe(self) -> dict:
        return {"set": self.name, "setting": self.setting, "models": self.models, "schedulers": self.schedulers,
                "adapters": self.adapters, "seed": self.seed,
                "frame": [self.width, self.height], "view_size": list(self.view_size),
                **{k: self.cfg[k] for k in ("steps", "guidance_scale", "keep", "canvas",
                                            "loop_closure", "mask_strategy",
                                            "paste_back", "batch_size", "group_size")}}


def _scheduler(cls_name: str, config, set_name: str, kind: str):
    """A diffusers scheduler class by name, from the model's own scheduler config (its betas)."""
    import diffusers

    cls = getattr(diffusers, cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, diffusers.SchedulerMixin)):
        raise PanogenError(f"generate.sets.{set_name}.schedulers.{kind} (or generate.schedulers.{kind}): "
                           f"{cls_name!r} is not a diffusers scheduler class; e.g. EulerDiscreteScheduler, "
                           "DDIMScheduler, PNDMScheduler, or null for the model's own")
    return cls.from_config(config)


def _load_adapter(pipe, folder: str, kind: str, model: str) -> None:
    """load_lora_weights of the `kind` adapter trained on `model`. Its adapter.json (written by
    train_adapter) must say so: at full size SD 2.1's and SD 2-inpainting's attention shapes match,
    so another kind's weights would load without a word. A shape mismatch is one clear error too."""
    path = Path(folder) / "pytorch_lora_weights.safetensors"
    if not path.exists():
        raise PanogenError(f"{path}: adapter missing; run the adapt rule")
    record_file = Path(folder) / "adapter.json"
    fix = f"give the {kind} adapter's folder, or retrain it on {model}: {rebuild_command(record_file)}"
    record = read_json(record_file, fix)
    if not isinstance(record, dict) or not {"kind", "base"} <= set(record):
        raise PanogenError(f"{record_file}: no 'kind' and 'base' keys (the adapter's kind and base model); {fix}")
    if record["kind"] != kind or not _same_model(record["base"], model):
        raise PanogenError(f"{record_file}: trained as the {record['kind']} adapter of {record['base']}, but given "
                           f"as the {kind} adapter of {model}; {fix}")
    try:
        pipe.load_lora_weights(folder)
    except (RuntimeError, ValueError, KeyError, OSError) as exc:
        raise PanogenError(f"{path}: does not fit the model {model} ({' '.join(str(exc).split())[:200]}); "
                           f"retrain it on this base model: {rebuild_command(record_file)}") from None


def _same_model(a: str, b: str) -> bool:
    """One model id, or one folder however its path is written."""
    return a == b or (Path(a).is_dir() and Path(b).is_dir() and Path(a).resolve() == Path(b).resolve())


def check_inputs(scan: str, viewpoints: list[str], captions: dict, views_dir, views_fmt: str, need_views: bool,
                 captions_file: str | Path) -> None:
    """Every caption (from captions_file) and (for inpainting) every view image is there, before
    any generation."""
    for vp in viewpoints:
        for ix in range(geometry.N_VIEWS):
            if (vp, ix) not in captions:
                raise PanogenError(f"{captions_file}: no caption for scan {scan} viewpoint {vp} view {ix}; "
                                   f"{recaption_hint(captions_file)}")
            if need_views:
                f = Path(views_dir) / scan / vp / f"{ix}.{views_fmt}"
                if not f.exists():
                    raise PanogenError(f"{f}: view image missing; {rebuild_views(Path(views_dir) / scan)}")


def select_viewpoints(viewpoints: list[str], limit: int | None, seed: int, scan: str) -> list[str]:
    """The viewpoints of a scan to generate: all, or a seeded sample of `limit`, in sorted order."""
    vps = sorted(viewpoints)
    if limit is not None and limit < len(vps):
        keep = rng(seed, "generate", "viewpoints", scan).permutation(len(vps))[:limit]
        vps = [vps[i] for i in sorted(keep)]
    return vps


def generate_scan(gen: EnvironmentGenerator, scan: str, viewpoints: list[str], captions: dict,
                  views_dir: str | Path | None, views_fmt: str, out_dir: str | Path, progress: bool = True,
                  commit: bool = True) -> int:
    """Write {out_dir}/{viewpoint}/{ix}.png and generation.json for each viewpoint; resumable.

    captions: {(viewpoint, view): caption}, checked by check_inputs first. Returns the number of
    panoramas generated now.
    commit=False leaves the finished scan in its staging folder (commit_scan moves it): a job of
    several scans commits them together, so a failed job (whose declared outputs Snakemake
    deletes) keeps every finished panorama staged for the restart."""

    inpaint = gen.setting == "inpaint"
    stage = partial_dir(out_dir, run_fingerprint(
        {**gen.describe(), "scan": scan, "viewpoints": list(viewpoints),
         "captions": [captions[(vp, ix)] for vp in viewpoints for ix in range(geometry.N_VIEWS)]},
        models=gen.models, adapters=gen.adapters, views=str(Path(views_dir) / scan) if inpaint else None))
    size = gen.cfg["group_size"]
    groups = [viewpoints[i:i + size] for i in range(0, len(viewpoints), size)]
    done = 0
    for group in progress_bar(groups, desc=f"{gen.name} {scan}", progress=progress):
        todo = [vp for vp in group if not (stage / vp / "generation.json").exists()]
        if not todo:
            continue
        panos = [Panorama(scan, vp, [captions[(vp, ix)] for ix in range(geometry.N_VIEWS)],
                          read_views(Path(views_dir) / scan, vp, views_fmt) if gen.setting == "inpaint" else None)
                 for vp in group]  # the whole group, so its batches are the same as in an uninterrupted run
        for p, views in zip(panos, gen.generate(panos)):
            if p.viewpoint not in todo:
                continue
            with atomic_dir(stage / p.viewpoint) as tmp:
                for ix, img in enumerate(views):
                    Image.fromarray(img).save(tmp / f"{ix}.png")
                (tmp / "generation.json").write_text(json.dumps({**gen.describe(), "scan": scan,
                                                                 "viewpoint": p.viewpoint}, indent=1) + "\n")
            done += 1
    if commit:
        commit_scan(out_dir)
    return done


def commit_scan(out_dir: str | Path) -> None:
    """Move a scan staged by generate_scan(commit=False) onto out_dir."""
    commit_dir(partial_path(out_dir), out_dir)

"""Image encoders behind one interface: `encode(images uint8 (N, H, W, 3)) -> (N, D) float32`.

One class, `ClipEncoder`, loads any transformers `CLIPModel` folder or id: the real CLIP ViT-B/16
(`openai/clip-vit-base-patch16`, 512-d projected image embeddings or the 768-d pre-projection
pooled features) and the embedded default's tiny CLIP (`models/tiny-clip`, made by
`python -m tools.pretrain_clip`). The row is [features, logits] with, after the
features, the region-class targets of DUET's masked region modelling, as the config decides:

- `logits: imagenet`: the 1,000 ImageNet logits of a ViT-B/16 classifier at `logits_model`
  (DUET's and PanoGen's files: 768 + 1000, 512 + 1000);
- `logits: zero_shot`: CLIP's zero-shot logits over the classes of `features.zero_shot_classes`
  (config.yaml's: the embedded world's room types, then its other objects), i.e.
  logit_scale * cos(image embedding, text embedding of "a photo of a kitchen", ...);
- `logits: none`: features only.

`crops: 3` reads the whole view at the model's resolution: the mean embedding of three square crops
(left, centre, right along the long side of the shortest-edge-resized view) where CLIP's own
preprocessing (`crops: 1`) keeps only the centre crop and so cuts a 4:3 view's outer eighths off;
3x the encoding.

`attrs()` gives the HDF5 file attributes (`encoder`, `feature_dim`, `logits_dim`, `logits`,
`logits_classes`, `crops`) so that readers know where the logits start.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from ..devices import torch_device, torch_dtype
from ..errors import PanogenError

LOGITS = ("none", "zero_shot", "imagenet")
CROPS = (1, 3)


def class_prompts(phrases, prompt: str) -> list[str]:
    """"a photo of a kitchen": the prompt, then what each class's column names."""
    return [f"{prompt} {p}" for p in phrases]


def _pooled(out) -> torch.Tensor:
    # transformers 5 returns a model output whose pooler_output is the projection; 4.x a tensor
    return out if isinstance(out, torch.Tensor) else out.pooler_output


def image_embeds(model, pixel_values: torch.Tensor) -> torch.Tensor:
    """Projected CLIP image embeddings (not normalised)."""
    return _pooled(model.get_image_features(pixel_values=pixel_values))


def text_embeds(model, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
    """Projected CLIP text embeddings (not normalised)."""
    return _pooled(model.get_text_features(input_ids=input_ids, attention_mask=attention_mask))


class ClipEncoder:
    """The settings are those of the config's `features` section (`extract.encoder_from_config`); `zero_shot_classes`
    maps each zero-shot column's class to what its prompt names ("stairs": "a staircase")."""

    def __init__(self, model: str, *, pre_projection: bool, logits: str, logits_model: str | None, device: str,
                 dtype: str, batch_size: int, prompt: str, crops: int, zero_shot_classes: dict[str, str]):
        from transformers import AutoModelForImageClassification, CLIPModel

        if logits not in LOGITS:
            raise PanogenError(f"features.logits: {logits!r}, expected one of {', '.join(LOGITS)}")
        if logits == "imagenet" and not logits_model:
            raise PanogenError("features.logits_model: logits 'imagenet' needs the path or id of an ImageNet "
                               "classifier (e.g. google/vit-base-patch16-224);"
                               " or set features.logits to zero_shot/none")
        if crops not in CROPS:
            raise PanogenError(f"features.crops: {crops!r}, expected 1 (CLIP's centre crop) or 3 (the whole view)")
        self.name, self.logits, self.crops = str(model), logits, crops
        self.device, self.batch_size = torch_device(device, "features.device"), batch_size
        self.dtype = torch_dtype(dtype, "features.dtype")
        self.pre_projection = pre_projection
        self.model, self.processor = _load(CLIPModel, model, self.dtype, device)
        if crops == 3 and not (self.processor.do_center_crop and "shortest_edge" in self.processor.size):
            raise PanogenError(f"features.crops: 3 needs a processor that resizes the shortest edge and centre-crops; "
                               f"{self.name}'s does not (it already sees the whole view): set features.crops to 1")
        self.tokenizer = None
        self.classifier = self.cls_processor = None
        self.classes: list[str] = []
        if logits == "imagenet":
            self.classifier, self.cls_processor = _load(AutoModelForImageClassification,
                                                        logits_model, self.dtype, device)
            labels = self.classifier.config.id2label
            self.classes = [labels[i] for i in range(self.classifier.config.num_labels)]
        elif logits == "zero_shot":
            if not zero_shot_classes:
                raise PanogenError("features.zero_shot_classes: logits 'zero_shot' needs the classes and their "
                                   "prompt phrases (config.yaml's); or set features.logits to imagenet/none")
            self.classes = list(zero_shot_classes)
            self._class_emb = F.normalize(self.encode_text(class_prompts(zero_shot_classes.values(), prompt)), dim=-1)


    # ------------------------------------------------------------------ dimensions and attributes
    @property
    def feature_dim(self) -> int:
        c = self.model.config
        return c.vision_config.hidden_size if self.pre_projection else c.projection_dim

    @property
    def logits_dim(self) -> int:
        return len(self.classes)

    @property
    def dim(self) -> int:
        return self.feature_dim + self.logits_dim

    def attrs(self) -> dict:
        """File-level HDF5 attributes: where the logits start and what they are, and which weights
        made them (`encoder_weights`: see `weights_fingerprint`)."""
        attrs = {"encoder": self.name, "encoder_weights": weights_fingerprint(self.name, self.model),
                 "feature_dim": self.feature_dim, "logits_dim": self.logits_dim, "logits": self.logits,
                 "pre_projection": bool(self.pre_projection), "crops": self.crops}
        return {**attrs, "logits_classes": list(self.classes)} if self.classes else attrs

    # ------------------------------------------------------------------ encoding
    def _tokenizer(self):
        if self.tokenizer is None:
            from transformers import AutoTokenizer

            try:
                self.tokenizer = AutoTokenizer.from_pretrained(self.name)
            except (OSError, ValueError) as exc:
                raise PanogenError(f"features: no tokenizer with {self.name!r} ({str(exc).splitlines()[0]}); "
                                   "save one beside the model (tokenizer.save_pretrained)") from None
            probe = self.tokenizer("a photo of a kitchen").input_ids
            if len(set(probe) - set(self.tokenizer.all_special_ids)) < 2:  # an empty vocabulary, silently
                raise PanogenError(f"features: the tokenizer of {self.name!r} maps text to special tokens only; "
                                   "re-save it with tokenizer.save_pretrained")
        return self.tokenizer

    @torch.no_grad()
    def encode_text(self, texts: list[str]) -> torch.Tensor:
        """Projected text embeddings (N, projection_dim), float32 on the CPU."""
        tok = self._tokenizer()
        out = []
        for s in range(0, len(texts), self.batch_size):
            t = tok(list(texts[s:s + self.batch_size]), padding=True, truncation=True, return_tensors="pt")
            out.append(text_embeds(self.model, t.input_ids.to(self.device),
                                   t.attention_mask.to(self.device)).float().cpu())
        return torch.cat(out)

    @torch.no_grad()
    def _batches(self, images: np.ndarray):
        """(projected embeddings, the row without logits, logits) per batch."""
        images = np.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            raise PanogenError(f"features: images must be uint8 (N, H, W, 3), got {images.dtype} {images.shape}")
        for s in range(0, len(images), self.batch_size):
            batch = list(images[s:s + self.batch_size])
            pooled = self._pooled(batch)
            proj = self.model.visual_projection(pooled).float()
            feat = pooled.float() if self.pre_projection else proj
            logits = None
            if self.logits == "imagenet":
                cpx = self.cls_processor(images=batch, return_tensors="pt")["pixel_values"].to(self.device, self.dtype)
                logits = self.classifier(pixel_values=cpx).logits.float()
            elif self.logits == "zero_shot":
                scale = self.model.logit_scale.exp().float()
                logits = scale * F.normalize(proj, dim=-1) @ self._class_emb.to(proj.device).T
            yield proj.cpu(), feat.cpu(), None if logits is None else logits.cpu()

    def _pooled(self, batch: list[np.ndarray]) -> torch.Tensor:
        """The vision tower's pooled output; with crops 3 its mean over the three crops (the projection
        is linear, so the projected embedding is the mean of the crops' embeddings too)."""
        if self.crops == 1:
            px = self.processor(images=batch, return_tensors="pt")["pixel_values"].to(self.device, self.dtype)
            return self.model.vision_model(pixel_values=px).pooler_output
        px = self.processor(images=batch, do_center_crop=False, return_tensors="pt")["pixel_values"]
        s = self.processor.crop_size["height"]
        axis = -1 if px.shape[-1] >= px.shape[-2] else -2  # the long side
        n = px.shape[axis]
        crops = [px.narrow(axis, o, s) for o in (0, (n - s) // 2, n - s)]
        return torch.stack([self.model.vision_model(pixel_values=c.to(self.device, self.dtype)).pooler_output
                            for c in crops]).mean(0)

    def encode(self, images: np.ndarray) -> np.ndarray:
        """Rows [features, logits] (N, dim) float32."""
        out = [torch.cat([f] + ([lg] if lg is not None else []), dim=1) for _, f, lg in self._batches(images)]
        return torch.cat(out).numpy().astype(np.float32) if out else np.zeros((0, self.dim), np.float32)

    def embed_images(self, images: np.ndarray) -> np.ndarray:
        """Projected image embeddings (N, projection_dim), the space shared with encode_text."""
        out = [p for p, _, _ in self._batches(images)]
        return torch.cat(out).numpy().astype(np.float32)


def weights_fingerprint(name: str, model) -> str:
    """sha256 (16 hex digits) of a local folder's weight files, or the hub commit of a model id: the
    same folder name with new weights must not pass for the old features."""
    from pathlib import Path

    folder = Path(name)
    if folder.is_dir():
        import hashlib

        h = hashlib.sha256()
        for f in sorted(folder.glob("*.safetensors")) + sorted(folder.glob("*.bin")):
            with open(f, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
        return "sha256:" + h.hexdigest()[:16]
    return f"hub:{getattr(model.config, '_commit_hash', None) or 'unknown'}"


def _load(cls, name: str, dtype: torch.dtype, device: str):
    from transformers import AutoImageProcessor

    try:
        return (cls.from_pretrained(name, dtype=dtype).to(device).eval().requires_grad_(False),
                AutoImageProcessor.from_pretrained(name))
    except (OSError, ValueError) as exc:
        raise PanogenError(f"features: cannot load {name!r} ({str(exc).splitlines()[0]}); "
                           "give a local folder or a model id available offline") from None

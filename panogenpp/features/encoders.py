"""Image encoders behind one interface: `encode(images uint8 (N, H, W, 3)) -> (N, D) float32`.

Real: CLIP ViT-B/16 through transformers (openai/clip-vit-base-patch16), 512-d projected image
embeddings or the 768-d pre-projection pooled features, optionally followed by the 1,000 ImageNet
logits of a ViT-B/16 classifier at a local path (DUET's masked region modelling targets).
"""

from __future__ import annotations

import numpy as np
import torch

from ..diffusion.pipelines import torch_dtype
from ..errors import PanogenError


class ClipEncoder:
    def __init__(self, model: str, pre_projection: bool = False, logits_model: str | None = None,
                 device: str = "cpu", dtype: str = "float32", batch_size: int = 64):
        from transformers import AutoModelForImageClassification, CLIPModel

        self.device, self.dtype, self.batch_size = device, torch_dtype(dtype), batch_size
        self.pre_projection = pre_projection
        self.model, self.processor = _load(CLIPModel, model, self.dtype, device)
        self.classifier = self.cls_processor = None
        if logits_model:
            self.classifier, self.cls_processor = _load(AutoModelForImageClassification, logits_model, self.dtype, device)

    @property
    def dim(self) -> int:
        c = self.model.config
        d = c.vision_config.hidden_size if self.pre_projection else c.projection_dim
        return d + (self.classifier.config.num_labels if self.classifier is not None else 0)

    @torch.no_grad()
    def encode(self, images: np.ndarray) -> np.ndarray:
        out = []
        for s in range(0, len(images), self.batch_size):
            batch = list(images[s:s + self.batch_size])
            px = self.processor(images=batch, return_tensors="pt")["pixel_values"].to(self.device, self.dtype)
            if self.pre_projection:
                f = self.model.vision_model(pixel_values=px).pooler_output
            else:
                f = self.model.get_image_features(pixel_values=px)
                f = f if isinstance(f, torch.Tensor) else f.pooler_output
            parts = [f.float()]
            if self.classifier is not None:
                cpx = self.cls_processor(images=batch, return_tensors="pt")["pixel_values"].to(self.device, self.dtype)
                parts.append(self.classifier(pixel_values=cpx).logits.float())
            out.append(torch.cat(parts, dim=1).cpu().numpy())
        return np.concatenate(out).astype(np.float32)


def _load(cls, name: str, dtype: torch.dtype, device: str):
    from transformers import AutoImageProcessor

    try:
        return cls.from_pretrained(name, dtype=dtype).to(device).eval(), AutoImageProcessor.from_pretrained(name)
    except (OSError, ValueError) as exc:
        raise PanogenError(f"features: cannot load {name!r} ({str(exc).splitlines()[0]}); "
                           "give a local folder or a model id available offline") from None

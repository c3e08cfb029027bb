"""The base models: text-to-image and inpainting pipelines from a model id or a local folder.

Real defaults: stabilityai/stable-diffusion-2-1-base and stabilityai/stable-diffusion-2-inpainting.
The embedded default: models/tiny-sd/text2img and models/tiny-sd/inpaint, the same classes saved
with save_pretrained, loaded by the same code.
"""

from __future__ import annotations

import torch

from ..devices import torch_device, torch_dtype
from ..errors import PanogenError
from ..io import library_bars_on_terminal_only


def load_pipeline(model: str, inpainting: bool, device: str, dtype: str, attention: str, vae_slicing: bool):
    """StableDiffusion(Inpaint)Pipeline on `device` in `dtype`; attention: sdpa | slicing | xformers.

    vae_slicing runs the VAE one image at a time: less memory (SD decodes 36 views of 512x512 at
    once otherwise). Measured on the tiny models (benchmarks/RESULTS.md): the same speed with one CPU
    thread, 15% slower batched generation with two.
    """
    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline

    library_bars_on_terminal_only()
    cls = StableDiffusionInpaintPipeline if inpainting else StableDiffusionPipeline
    device = torch_device(device, "diffusion.device")  # before the model loads
    try:
        pipe = cls.from_pretrained(model, dtype=torch_dtype(dtype, "diffusion.dtype"), safety_checker=None,
                                   requires_safety_checker=False)
    except (OSError, ValueError) as exc:
        raise PanogenError(f"model {model!r}: cannot load a {cls.__name__} ({str(exc).splitlines()[0]}); "
                           "give a local diffusers folder or a model id available offline") from None
    pipe.set_progress_bar_config(disable=True)
    if attention == "slicing":
        pipe.enable_attention_slicing()
    elif attention == "xformers":
        pipe.enable_xformers_memory_efficient_attention()
    elif attention != "sdpa":
        raise PanogenError(f"diffusion.attention: {attention!r}, expected sdpa, slicing or xformers")
    if vae_slicing:
        pipe.vae.enable_slicing()
    return pipe.to(device)

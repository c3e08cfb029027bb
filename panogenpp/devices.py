"""Devices and dtypes from config strings ("cuda:0", "bfloat16"), each one clear error when unusable."""

from __future__ import annotations

from .errors import PanogenError

DTYPES = ("float32", "bfloat16", "float16")


def torch_dtype(name: str, key: str = "dtype"):
    """The torch dtype named `name`; `key` is the config key the name came from (for the error)."""
    import torch

    if name not in DTYPES:
        raise PanogenError(f"{key}: {name!r} is not one of {', '.join(DTYPES)}")
    return getattr(torch, name)


def torch_device(name: str, key: str = "device"):
    """The torch device named `name` (cpu, cuda, cuda:N, or auto: cuda when there is one)."""
    import torch

    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise PanogenError(f"{key}: {name!r} but this torch sees no CUDA device (a CPU-only build, or no GPU); "
                           "set it to cpu, or install the CUDA build of torch")
    try:
        return torch.device(name)
    except RuntimeError:
        raise PanogenError(f"{key}: {name!r} is not a torch device (cpu, cuda, cuda:0, auto)") from None

"""BLIP-2 captions (the paper: BLIP-2 FlanT5-xxl prompted with "a photo of").

The model is a transformers `Blip2ForConditionalGeneration` loaded with `from_pretrained` from a
model id (`Salesforce/blip2-flan-t5-xxl`, needs the hub or its cache) or a local folder (the tiny
offline model of `panogenpp.captions.tiny` is one). Decoding is greedy, so a view's caption does
not depend on the batch it was in.

Decoder-only language models (BLIP-2 OPT) return the prompt followed by the continuation;
encoder-decoder ones (BLIP-2 FlanT5) return the continuation only. `strip_prompt` removes an echoed
prompt, and the stored caption is `"{prompt} {continuation}"` either way, so every caption reads
"a photo of ...", like the world backend's.
"""

from __future__ import annotations

import copy

from ..errors import PanogenError

DTYPES = ("float32", "bfloat16", "float16")


def strip_prompt(text: str, prompt: str) -> str:
    """The decoded text without an echoed prompt and without surrounding/duplicate whitespace."""
    t = " ".join(text.split())
    p = " ".join(prompt.split())
    if p and t.lower().startswith(p.lower()) and (len(t) == len(p) or not t[len(p)].isalnum()):
        t = t[len(p):].lstrip(" ,:;-")
    return t.strip()


def compose(continuation: str, prompt: str, prepend_prompt: bool = True) -> str:
    p = " ".join(prompt.split())
    if not prepend_prompt or not p:
        return continuation
    return f"{p} {continuation}" if continuation else p


def _torch_dtype(name: str):
    import torch

    if name not in DTYPES:
        raise PanogenError(f"captions.dtype: {name!r} is not one of {', '.join(DTYPES)}")
    return getattr(torch, name)


def _device(name: str):
    import torch

    name = name or "cpu"
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise PanogenError(f"captions.device: {name!r} but no CUDA device is available; use device: cpu")
    try:
        return torch.device(name)
    except RuntimeError:
        raise PanogenError(f"captions.device: {name!r} is not a torch device (cpu, cuda, cuda:0, auto)") from None


class Blip2Captioner:
    def __init__(self, model: str, prompt: str = "a photo of", batch_size: int = 8, dtype: str = "float32",
                 device: str = "cpu", max_new_tokens: int = 30, prepend_prompt: bool = True):
        import torch
        from transformers import Blip2ForConditionalGeneration, Blip2Processor

        if int(batch_size) < 1:
            raise PanogenError(f"captions.batch_size: {batch_size!r} must be at least 1")
        self.prompt = prompt
        self.batch_size = int(batch_size)
        self.max_new_tokens = int(max_new_tokens)
        self.prepend_prompt = prepend_prompt
        self.dtype = _torch_dtype(dtype)
        self.device = _device(device)
        try:
            self.processor = Blip2Processor.from_pretrained(model)
            self.model = Blip2ForConditionalGeneration.from_pretrained(model, dtype=self.dtype)
        except (OSError, ValueError) as exc:
            first = " ".join(str(exc).split()).split(". ")[0][:200] or type(exc).__name__
            raise PanogenError(f"captions.model {model!r}: cannot load BLIP-2 ({first}); give a local "
                               "folder or a model id that is in the Hugging Face cache") from None
        if getattr(self.processor, "num_query_tokens", None) is None:  # checkpoints saved before transformers 4.47
            self.processor.num_query_tokens = self.model.config.num_query_tokens
        self.model.to(self.device).eval()
        self._torch = torch
        # Blip2ForConditionalGeneration.generate hands over to the language model, which would use
        # its own defaults; pass the checkpoint's generation_config.json explicitly, greedy.
        self._generation_config = copy.deepcopy(self.model.generation_config)
        self._generation_config.update(max_new_tokens=self.max_new_tokens, do_sample=False, num_beams=1)

    def _generate(self, images) -> list[str]:
        torch = self._torch
        inputs = self.processor(images=images, text=[self.prompt] * len(images), return_tensors="pt")
        inputs = {k: v.to(self.device) for k, v in inputs.items()}
        inputs["pixel_values"] = inputs["pixel_values"].to(self.dtype)
        with torch.inference_mode():
            out = self.model.generate(**inputs, generation_config=self._generation_config)
        if self.model.config.use_decoder_only_language_model:
            n = inputs["input_ids"].shape[1]  # decoder-only models return prompt + continuation
            if out.shape[1] >= n and torch.equal(out[:, :n], inputs["input_ids"]):
                out = out[:, n:]
        texts = self.processor.batch_decode(out, skip_special_tokens=True)
        return [compose(strip_prompt(t, self.prompt), self.prompt, self.prepend_prompt) for t in texts]

    def caption(self, items) -> list[str]:
        from . import load_image

        out: list[str] = []
        for i in range(0, len(items), self.batch_size):
            batch = items[i:i + self.batch_size]
            out += self._generate([load_image(it.image_path) for it in batch])
        return out


__all__ = ["Blip2Captioner", "strip_prompt", "compose", "DTYPES"]

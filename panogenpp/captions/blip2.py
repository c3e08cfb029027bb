"""BLIP-2 captions (the paper: BLIP-2 FlanT5-xxl prompted with "a photo of").

The model is a transformers `Blip2ForConditionalGeneration` loaded with `from_pretrained` from a
model id (`Salesforce/blip2-flan-t5-xxl`, needs the hub or its cache) or a local folder (the tiny
offline model of `panogenpp.captions.tiny` is one). Decoding is deterministic (beam search of
num_beams, 1 = greedy; no sampling): every view of a batch gets the same prompt, so no padding,
and a view's caption does not depend on the batch it was in.

Decoder-only language models (BLIP-2 OPT) return the prompt followed by the continuation;
encoder-decoder ones (BLIP-2 FlanT5) return the continuation only. `strip_prompt` removes an echoed
prompt, so the stored caption is the continuation either way (PanoGen's captions), or with
prepend_prompt `"{prompt} {continuation}"`, reading "a photo of ..." like the world backend's.
"""

from __future__ import annotations

import copy

from ..devices import torch_device, torch_dtype
from ..errors import PanogenError


def strip_prompt(text: str, prompt: str) -> str:
    """The decoded text without an echoed prompt and without surrounding/duplicate whitespace."""
    t = " ".join(text.split())
    p = " ".join(prompt.split())
    if p and t.lower().startswith(p.lower()) and (len(t) == len(p) or not t[len(p)].isalnum()):
        t = t[len(p):].lstrip(" ,:;-")
    return t.strip()


def compose(continuation: str, prompt: str, prepend_prompt: bool) -> str:
    p = " ".join(prompt.split())
    if not prepend_prompt or not p:
        return continuation
    return f"{p} {continuation}" if continuation else p


class Blip2Captioner:
    def __init__(self, model: str, *, prompt: str, batch_size: int, dtype: str, device: str, max_new_tokens: int,
                 min_new_tokens: int, num_beams: int, prepend_prompt: bool):
        import torch
        from transformers import Blip2ForConditionalGeneration, Blip2Processor

        for key, value in (("batch_size", batch_size), ("num_beams", num_beams), ("max_new_tokens", max_new_tokens)):
            if int(value) < 1:
                raise PanogenError(f"captions.{key}: {value!r} must be at least 1")
        if not 0 <= int(min_new_tokens) <= int(max_new_tokens):
            raise PanogenError(f"captions.min_new_tokens: {min_new_tokens!r} must lie in 0 .. captions.max_new_tokens "
                               f"({max_new_tokens})")
        self.prompt = prompt
        self.batch_size = int(batch_size)
        self.decoding = {"max_new_tokens": int(max_new_tokens), "min_new_tokens": int(min_new_tokens),
                         "num_beams": int(num_beams)}
        self.prepend_prompt = prepend_prompt
        self.dtype = torch_dtype(dtype, "captions.dtype")
        self.device = torch_device(device, "captions.device")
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
        # its own defaults; pass the checkpoint's generation_config.json explicitly, with ours.
        self._generation_config = copy.deepcopy(self.model.generation_config)
        self._generation_config.update(**self.decoding, do_sample=False, num_return_sequences=1)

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


__all__ = ["Blip2Captioner", "strip_prompt", "compose"]

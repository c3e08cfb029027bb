"""What a local model folder must hold for the config key that names it, read from its JSON files only
(no weights are loaded), so that a folder with a missing part or another architecture stops the
workflow at start-up with one line, not hours into a cluster job.

- diffusion.text2img / .inpaint and a set's own models: a diffusers Stable Diffusion folder
  (model_index.json; unet/, vae/, text_encoder/, tokenizer/, scheduler/), whose UNet reads the text
  encoder's width (SD 2.x: 1024, SD 1.5: 768) and the VAE's latents, with 4 input channels for
  text-to-image and 9 (latents, mask, masked image) for inpainting;
- captions.model: a BLIP-2 (model_type blip-2) with its processor;
- features.encoder: a CLIP (model_type clip) with its image processor;
- features.logits_model: an image classifier (id2label) with its image processor;
- agent.tokenizer.name: a tokenizer; agent.model.bert_init / lxmert_init: BERT / LXMERT of the agent's width.
"""

from __future__ import annotations

from pathlib import Path

from .errors import PanogenError, read_json

SD_PARTS = ("unet", "vae", "text_encoder", "tokenizer", "scheduler")


def _json(folder: Path, name: str, key: str, what: str) -> dict:
    path = folder / name
    if not path.is_file():
        raise PanogenError(f"{key}: {folder}: no {name} ({what}); give the whole folder as save_pretrained "
                           "wrote it (or as the hub download has it)")
    return read_json(path, f"download or save the model of {key} again")


def _has_tokenizer(folder: Path, key: str, what: str) -> None:
    _json(folder, "tokenizer_config.json", key, what)


def stable_diffusion(folder: Path, key: str, inpainting: bool) -> None:
    index = _json(folder, "model_index.json", key, "a diffusers pipeline folder's index")
    missing = [p for p in SD_PARTS if not (folder / p).is_dir()]
    if missing:
        raise PanogenError(f"{key}: {folder}: no {', '.join(f'{p}/' for p in missing)} (a Stable Diffusion folder "
                           f"holds {', '.join(f'{p}/' for p in SD_PARTS)}); download or save the whole pipeline")
    unet = _json(folder / "unet", "config.json", key, "the UNet's configuration")
    text = _json(folder / "text_encoder", "config.json", key, "the text encoder's configuration")
    vae = _json(folder / "vae", "config.json", key, "the VAE's configuration")
    _json(folder / "scheduler", "scheduler_config.json", key, "the scheduler's configuration")
    _has_tokenizer(folder / "tokenizer", key, "the tokenizer")
    latents = vae.get("latent_channels")
    wrong = []
    if unet.get("cross_attention_dim") != text.get("hidden_size"):
        wrong.append(f"the UNet's cross-attention width {unet.get('cross_attention_dim')} against the text "
                     f"encoder's {text.get('hidden_size')} (SD 2.x: 1024, SD 1.5: 768)")
    if unet.get("out_channels") != latents:
        wrong.append(f"the UNet's {unet.get('out_channels')} output channels against the VAE's {latents} latents")
    need = 2 * latents + 1 if inpainting else latents
    if isinstance(latents, int) and unet.get("in_channels") != need:
        kind = "an inpainting" if inpainting else "a text-to-image"
        wrong.append(f"the UNet's {unet.get('in_channels')} input channels where {kind} model has {need}")
    if wrong:
        name = index.get("_class_name", "pipeline")
        raise PanogenError(f"{key}: {folder} ({name}) does not fit: {'; '.join(wrong)}; give a folder whose parts "
                           "come from one model" + (" of the inpainting kind" if inpainting else ""))


def _model_type(folder: Path, key: str, expected: str, what: str) -> dict:
    meta = _json(folder, "config.json", key, f"{what}'s configuration")
    if meta.get("model_type") != expected:
        raise PanogenError(f"{key}: {folder} holds a {meta.get('model_type')!r} model where {what} "
                           f"(model_type {expected!r}) is expected; give {what} folder")
    return meta


def check_folder(key: str, folder: str | Path, cfg: dict, where: str = "config") -> None:
    """One PanogenError, prefixed with `where` (the config's name), when the folder named by config key
    `key` cannot be what the key needs."""
    try:
        _check(key, Path(folder), cfg)
    except PanogenError as exc:
        raise PanogenError(f"{where}: {exc}") from None


def _check(key: str, folder: Path, cfg: dict) -> None:
    if key.startswith("diffusion.") or key.startswith("generate.sets."):
        stable_diffusion(folder, key, inpainting=key.endswith("inpaint"))
    elif key == "captions.model":
        _model_type(folder, key, "blip-2", "a BLIP-2")
        if not (folder / "processor_config.json").is_file():  # transformers 5 saves the processor there
            _json(folder, "preprocessor_config.json", key, "BLIP-2's image processor")
        _has_tokenizer(folder, key, "BLIP-2's tokenizer")
    elif key == "features.encoder":
        _model_type(folder, key, "clip", "a CLIP")
        _json(folder, "preprocessor_config.json", key, "CLIP's image processor")
    elif key == "features.logits_model":
        meta = _json(folder, "config.json", key, "the classifier's configuration")
        if not meta.get("id2label"):
            raise PanogenError(f"{key}: {folder}: its config.json has no id2label; give an image classifier "
                               "(e.g. google/vit-base-patch16-224) for features.logits imagenet")
        _json(folder, "preprocessor_config.json", key, "the classifier's image processor")
    elif key == "agent.tokenizer.name":
        _has_tokenizer(folder, key, "a tokenizer")
    elif key in ("agent.model.bert_init", "agent.model.lxmert_init"):
        kind = "bert" if key.endswith("bert_init") else "lxmert"
        meta = _model_type(folder, key, kind, f"a {kind.upper()}")
        hidden = cfg["agent"]["model"]["hidden"]
        if meta.get("hidden_size") != hidden:
            raise PanogenError(f"{key}: {folder}: hidden size {meta.get('hidden_size')} against agent.model.hidden "
                               f"{hidden}; size agent.model as the checkpoint is")


__all__ = ["check_folder", "stable_diffusion"]

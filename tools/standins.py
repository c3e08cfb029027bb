"""Random-weight stand-ins of the real run's models, at their published sizes, in the folders their ids
download to, so that `configs/real.yaml` can be rehearsed end to end offline (configs/rehearsal.yaml).

    python -m tools.standins OUT [--only ID ...] [--size full|small|tiny]

writes OUT/<hub id>/ for each model of the real config, with the classes, configuration and file
layout of the published checkpoint (save_pretrained), loaded by the project with `from_pretrained`
on the folder, as a user's local copy of the real weights is:

- stabilityai/stable-diffusion-2-1-base: UNet (865 M), VAE, OpenCLIP ViT-H text tower, tokenizer,
  PNDM scheduler; stabilityai/stable-diffusion-2-inpainting: the same with a 9-channel UNet;
- stable-diffusion-v1-5/stable-diffusion-inpainting (the PanoGen baseline's): SD 1.5's UNet
  (cross-attention 768, 8-dim heads) and CLIP ViT-L/14 text tower;
- openai/clip-vit-base-patch16 (CLIPModel + processor + tokenizer), google/vit-base-patch16-224
  (ViTForImageClassification, 1,000 classes), bert-base-uncased (BertModel + a 30,522-entry WordPiece
  tokenizer), unc-nlp/lxmert-base-uncased (LxmertForPreTraining);
- Salesforce/blip2-flan-t5-xxl: ViT-g's width (1408, 16 heads) with VIT_LAYERS of its 39 layers, the
  Q-Former, and FlanT5-xxl's width (d_model 4096, 64 heads, d_ff 10240) with T5_LAYERS encoder and
  decoder layers instead of 24 each: the full 11 B-parameter language model does not fit this machine's
  23 GB (22 GB in bf16), and the full ViT-g takes 4 s a view on 2 CPU cores (31 s for 8 in float32),
  40 min for one scan's views.

Weights are random (seeded), stored in float32 like the hubs' main branches; only their values differ
from the real checkpoints. Tokenizers are built here: CLIP-style BPE and T5 Unigram vocabularies over
the embedded world's words (the models keep their published vocabulary sizes), and BERT's WordPiece
with its special tokens at their real ids. `--size small` keeps every width and cuts every stack to one
layer: the architecture checks and code paths of the real run in seconds (in float32; a CPU without
bf16 units emulates bfloat16 about 7x slower). `--size tiny` also narrows every width (the same
classes and layout, 32-128 channels): the bfloat16 code paths at a size no CPU is slow at.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

T5_LAYERS = 2   # FlanT5-xxl: 24 encoder + 24 decoder layers (see the module docstring)
VIT_LAYERS = 8  # ViT-g: 39

# The words the stand-in tokenizers know whole (the embedded world's captions and instructions).
WORDS = (
    "a photo of an the with and in on at by to is are some two three view room living kitchen bedroom bathroom "
    "dining office laundry hallway stairs staircase closet wall walls floor ceiling door doorway window bed "
    "nightstand lamp wardrobe sofa armchair coffee table tv cabinet rug plant counter sink refrigerator stove "
    "toilet mirror bathtub desk computer bookshelf washing machine dryer shelves shelf bench picture chair chairs "
    "white grey gray black brown beige cream red orange yellow green blue purple pink dark light wooden wood tiled "
    "tile stone carpeted painted modern cozy bright small large interior house home inside corner next there "
    "walk go turn left right straight forward past through into out of up down stop wait until enter exit "
    "leave head toward towards then after before first second third last near front behind around across "
    "upstairs downstairs hall entrance opposite end bring find me pillow object"
).split()


def clip_tokenizer(max_length: int = 77, pad_token: str | None = None):
    """A CLIP byte-level BPE over WORDS (tools.tiny_sd's trainer); SD 2's pads with "!"."""
    from tools.tiny_sd import train_tokenizer

    tok = train_tokenizer([" ".join(WORDS)] + WORDS, vocab_size=2048, max_length=max_length)
    if pad_token is not None:
        tok.pad_token = pad_token
    return tok


def bert_tokenizer(max_length: int = 512):
    """A lower-cased WordPiece with bert-base-uncased's layout: [PAD] 0, [unused*], [UNK] 100, [CLS] 101,
    [SEP] 102, [MASK] 103, then characters and words, filled with [unused*] to 30,522 entries."""
    from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, processors
    from transformers import BertTokenizerFast

    chars = sorted(set("abcdefghijklmnopqrstuvwxyz0123456789.,;:!?'\"-()"))
    vocab = ["[PAD]"] + [f"[unused{i}]" for i in range(99)] + ["[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    vocab += chars + ["##" + c for c in chars] + sorted(set(WORDS) - set(chars))  # "a" is a word and a character
    vocab += [f"[unused{i}]" for i in range(99, 99 + 30522 - len(vocab))]
    tok = Tokenizer(models.WordPiece({t: i for i, t in enumerate(vocab)}, unk_token="[UNK]"))
    tok.normalizer, tok.pre_tokenizer = normalizers.BertNormalizer(lowercase=True), pre_tokenizers.BertPreTokenizer()
    tok.decoder = decoders.WordPiece()
    tok.post_processor = processors.TemplateProcessing(single="[CLS] $A [SEP]", pair="[CLS] $A [SEP] $B [SEP]",
                                                       special_tokens=[("[CLS]", 101), ("[SEP]", 102)])
    return BertTokenizerFast(tokenizer_object=tok, do_lower_case=True, model_max_length=max_length)


SIZES = ("full", "small", "tiny")


def _layers(n: int, size: str) -> int:
    return n if size == "full" else 1


def _width(published, tiny, size: str):
    """A width (or a tuple of them) as published, or the tiny stand-ins' narrow one."""
    return tiny if size == "tiny" else published


# ----------------------------------------------------------------------------- Stable Diffusion

def _unet(in_channels: int, cross_attention_dim: int, head_dim, linear: bool, size: str):
    from diffusers import UNet2DConditionModel

    return UNet2DConditionModel(  # the published unet/config.json (SD 1.5 and 2.x share all but these)
        sample_size=64, in_channels=in_channels, out_channels=4, layers_per_block=_layers(2, size),
        down_block_types=("CrossAttnDownBlock2D",) * 3 + ("DownBlock2D",),
        up_block_types=("UpBlock2D",) + ("CrossAttnUpBlock2D",) * 3,
        block_out_channels=_width((320, 640, 1280, 1280), (32, 64, 64, 64), size),
        attention_head_dim=head_dim, cross_attention_dim=cross_attention_dim, use_linear_projection=linear,
        norm_num_groups=32, norm_eps=1e-5, act_fn="silu", flip_sin_to_cos=True, freq_shift=0)


def _vae(size: str):
    from diffusers import AutoencoderKL

    return AutoencoderKL(in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D",) * 4,
                         up_block_types=("UpDecoderBlock2D",) * 4,
                         block_out_channels=_width((128, 256, 512, 512), (32, 32, 32, 32), size),
                         layers_per_block=_layers(2, size), latent_channels=4, norm_num_groups=32,
                         sample_size=512, act_fn="silu")


def _text_encoder(tok, hidden: int, ffn: int, layers: int, heads: int, act: str, projection: int, size: str):
    from transformers import CLIPTextConfig, CLIPTextModel

    return CLIPTextModel(CLIPTextConfig(
        vocab_size=49408, hidden_size=hidden, intermediate_size=ffn, num_hidden_layers=_layers(layers, size),
        num_attention_heads=heads, max_position_embeddings=77, hidden_act=act, projection_dim=projection,
        bos_token_id=tok.bos_token_id, eos_token_id=tok.eos_token_id, pad_token_id=tok.pad_token_id))


def _scheduler():
    from diffusers import PNDMScheduler

    return PNDMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear", num_train_timesteps=1000,
                         prediction_type="epsilon", set_alpha_to_one=False, skip_prk_steps=True, steps_offset=1)


def sd_components(version: str, inpainting: bool, size: str = "full") -> dict:
    """A Stable Diffusion pipeline's parts, keyed as its folder's subfolders. version "2": SD 2.x (OpenCLIP
    ViT-H text tower, 1024-wide cross-attention, linear projections); "1.5": SD 1.5 (CLIP ViT-L/14
    text tower, 768, 8-dim heads)."""
    channels = 9 if inpainting else 4
    if version == "2":
        tok = clip_tokenizer(pad_token="!")
        width = _width(1024, 64, size)
        text = _text_encoder(tok, width, _width(4096, 128, size), 23, _width(16, 4, size), "gelu",
                             _width(512, 32, size), size)
        unet = _unet(channels, width, _width((5, 10, 20, 20), (2, 4, 4, 4), size), True, size)
    else:
        tok = clip_tokenizer()
        width = _width(768, 64, size)
        text = _text_encoder(tok, width, _width(3072, 128, size), 12, _width(12, 4, size), "quick_gelu", width, size)
        unet = _unet(channels, width, 8, False, size)
    return {"vae": _vae(size), "text_encoder": text, "tokenizer": tok, "unet": unet, "scheduler": _scheduler()}


def stable_diffusion(out: Path, version: str, inpainting: bool, size: str) -> None:
    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline

    cls = StableDiffusionInpaintPipeline if inpainting else StableDiffusionPipeline
    pipe = cls(**sd_components(version, inpainting, size), safety_checker=None, feature_extractor=None,
               requires_safety_checker=False)
    pipe.save_pretrained(out, safe_serialization=True)


# ----------------------------------------------------------------------------- features and agent

def clip(out: Path, size: str) -> None:
    from transformers import CLIPConfig, CLIPImageProcessorPil, CLIPModel

    tok = clip_tokenizer()
    config = CLIPConfig(
        text_config={"vocab_size": 49408, "hidden_size": _width(512, 64, size),
                     "intermediate_size": _width(2048, 128, size), "num_hidden_layers": _layers(12, size),
                     "num_attention_heads": _width(8, 4, size), "max_position_embeddings": 77,
                     "hidden_act": "quick_gelu", "bos_token_id": tok.bos_token_id, "eos_token_id": tok.eos_token_id,
                     "pad_token_id": tok.pad_token_id},
        vision_config={"hidden_size": _width(768, 64, size), "intermediate_size": _width(3072, 128, size),
                       "num_hidden_layers": _layers(12, size), "num_attention_heads": _width(12, 4, size),
                       "image_size": 224, "patch_size": 16, "hidden_act": "quick_gelu"},
        projection_dim=_width(512, 32, size))
    CLIPModel(config).save_pretrained(out)
    CLIPImageProcessorPil(size={"shortest_edge": 224}, crop_size={"height": 224, "width": 224}).save_pretrained(out)
    tok.save_pretrained(out)


def vit_classifier(out: Path, size: str) -> None:
    from transformers import ViTConfig, ViTForImageClassification, ViTImageProcessorPil

    labels = {i: f"imagenet class {i}" for i in range(1000)}  # the real id2label names ImageNet's classes
    config = ViTConfig(hidden_size=_width(768, 64, size), intermediate_size=_width(3072, 128, size),
                       num_hidden_layers=_layers(12, size), num_attention_heads=_width(12, 4, size),
                       image_size=224, patch_size=16, id2label=labels,
                       label2id={v: k for k, v in labels.items()})
    ViTForImageClassification(config).save_pretrained(out)
    ViTImageProcessorPil(size={"height": 224, "width": 224}, image_mean=[0.5] * 3,
                         image_std=[0.5] * 3).save_pretrained(out)


def _bert_widths(size: str) -> dict:
    """BertConfig() and LxmertConfig() are BERT-base's widths; the tiny stand-ins' narrow ones."""
    return {} if size != "tiny" else {"hidden_size": 64, "intermediate_size": 128, "num_attention_heads": 4}


def bert(out: Path, size: str) -> None:
    from transformers import BertConfig, BertModel

    BertModel(BertConfig(num_hidden_layers=_layers(12, size), **_bert_widths(size))).save_pretrained(out)
    bert_tokenizer().save_pretrained(out)


def lxmert(out: Path, size: str) -> None:
    from transformers import LxmertConfig, LxmertForPreTraining

    n = {} if size == "full" else {"l_layers": 1, "x_layers": 1, "r_layers": 1}  # lxmert-base: 9, 5, 5
    LxmertForPreTraining(LxmertConfig(**n, **_bert_widths(size))).save_pretrained(out)
    bert_tokenizer().save_pretrained(out)


# ----------------------------------------------------------------------------- BLIP-2

def blip2(out: Path, size: str) -> None:
    from transformers import (Blip2Config, Blip2ForConditionalGeneration, Blip2Processor, Blip2QFormerConfig,
                              Blip2VisionConfig, T5Config)
    from transformers.models.blip.image_processing_pil_blip import BlipImageProcessorPil

    from tools.tiny_blip2 import build_tokenizer

    tok = build_tokenizer()
    tok.model_max_length = 512
    image = tok.convert_tokens_to_ids("<image>")
    layers = T5_LAYERS if size == "full" else 1
    vit, qformer_width = _width(1408, 64, size), _width(768, 64, size)
    text = T5Config(vocab_size=32128, d_model=_width(4096, 64, size), d_kv=_width(64, 16, size),
                    d_ff=_width(10240, 128, size), num_layers=layers, num_decoder_layers=layers,
                    num_heads=_width(64, 4, size), feed_forward_proj="gated-gelu", tie_word_embeddings=False,
                    pad_token_id=tok.pad_token_id, eos_token_id=tok.eos_token_id,
                    decoder_start_token_id=tok.pad_token_id)
    vision = Blip2VisionConfig(hidden_size=vit, intermediate_size=_width(6144, 128, size),
                               num_hidden_layers=_layers(VIT_LAYERS, size), num_attention_heads=_width(16, 4, size),
                               image_size=224, patch_size=14, layer_norm_eps=1e-6)
    qformer = Blip2QFormerConfig(hidden_size=qformer_width, num_hidden_layers=12 if size == "full" else 2,
                                 num_attention_heads=_width(12, 4, size), intermediate_size=_width(3072, 128, size),
                                 cross_attention_frequency=2, encoder_hidden_size=vit)
    config = Blip2Config(vision_config=vision.to_dict(), qformer_config=qformer.to_dict(), text_config=text.to_dict(),
                         num_query_tokens=32, image_token_index=image)
    model = Blip2ForConditionalGeneration(config).eval()
    gc = model.generation_config
    gc.eos_token_id, gc.pad_token_id, gc.decoder_start_token_id = tok.eos_token_id, tok.pad_token_id, tok.pad_token_id
    # random weights: keep decoding to the words the stand-in tokenizer has (its vocabulary is smaller
    # than the model's 32,128, as the real one's 32,100 is), and away from padding
    gc.suppress_tokens = [tok.pad_token_id, tok.unk_token_id, image] + list(range(len(tok), 32128))
    model.save_pretrained(out)
    processor = BlipImageProcessorPil(size={"height": 224, "width": 224},
                                      image_mean=[0.48145466, 0.4578275, 0.40821073],
                                      image_std=[0.26862954, 0.26130258, 0.27577711])
    Blip2Processor(image_processor=processor, tokenizer=tok, num_query_tokens=32).save_pretrained(out)


BUILDERS = {
    "stabilityai/stable-diffusion-2-1-base": lambda o, s: stable_diffusion(o, "2", False, s),
    "stabilityai/stable-diffusion-2-inpainting": lambda o, s: stable_diffusion(o, "2", True, s),
    "stable-diffusion-v1-5/stable-diffusion-inpainting": lambda o, s: stable_diffusion(o, "1.5", True, s),
    "openai/clip-vit-base-patch16": clip,
    "google/vit-base-patch16-224": vit_classifier,
    "bert-base-uncased": bert,
    "unc-nlp/lxmert-base-uncased": lxmert,
    "Salesforce/blip2-flan-t5-xxl": blip2,
}


def build(out: str | Path, only=None, size: str = "full", seed: int = 0, dtype: str = "float32") -> list[Path]:
    """Write the stand-ins under out/<id> (each atomically; an existing folder is kept) at `size` (SIZES),
    their weights stored in `dtype`; their paths."""
    if size not in SIZES:
        raise SystemExit(f"--size {size}: not one of {', '.join(SIZES)}")
    from panogenpp.io import atomic_dir

    out, written = Path(out), []
    for i, name in enumerate(only or BUILDERS):
        if name not in BUILDERS:
            raise SystemExit(f"--only {name}: not a stand-in; known: {', '.join(BUILDERS)}")
        folder = out / name
        if not folder.is_dir():
            torch.manual_seed(seed + i)
            torch.set_default_dtype(getattr(torch, dtype))  # the modules are created, and saved, in dtype
            try:
                with atomic_dir(folder) as tmp:
                    BUILDERS[name](tmp, size)
            finally:
                torch.set_default_dtype(torch.float32)
        written.append(folder)
    return written


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tools.standins", description=__doc__.split("\n")[0])
    ap.add_argument("out", help="folder to write OUT/<hub id>/ into (configs/rehearsal.yaml: models/standins)")
    ap.add_argument("--only", action="append", help="one model id (repeatable); default all")
    ap.add_argument("--size", default="full", choices=SIZES,
                    help="full: as published (BLIP-2 cut, see above); small: every stack one layer deep, widths as "
                         "published; tiny: one layer, narrow widths")
    ap.add_argument("--dtype", default="float32", choices=("float32", "bfloat16", "float16"),
                    help="the stored weights' dtype (the hubs' main branches: float32)")
    args = ap.parse_args(argv)
    for path in build(args.out, args.only, args.size, dtype=args.dtype):
        print(path)


if __name__ == "__main__":
    main()

"""A tiny BLIP-2 (ViT + Q-Former + Flan-T5-style encoder-decoder), built offline.

It has the classes and file layout of `Salesforce/blip2-flan-t5-xxl` (Blip2ForConditionalGeneration
with a T5 language model, a Unigram T5 tokenizer with an "<image>" token, a BLIP image processor,
a Blip2Processor with `num_query_tokens`), saved with `save_pretrained`, so the code that loads the
real checkpoint loads this one. Weights are random (seeded): it exercises the code path, not
caption quality.

    python -m tools.tiny_blip2 OUT_DIR [--seed 0] [--text-model t5|opt]
"""

from __future__ import annotations

import argparse
from pathlib import Path

# Words the tokenizer knows as whole pieces; anything else falls back to single characters.
_WORDS = (
    "a photo of an the with and in on at by to is are some two three view room "
    "living kitchen bedroom bathroom dining office laundry hallway stairs closet "
    "wall walls floor ceiling door doorway window bed nightstand lamp wardrobe sofa armchair coffee "
    "table tv cabinet rug plant counter sink refrigerator stove toilet mirror bathtub desk computer "
    "bookshelf washing machine dryer shelves bench picture chair chairs "
    "white grey gray black brown beige cream red orange yellow green blue purple pink dark light "
    "wooden wood tiled tile stone carpeted painted wallpapered modern cozy bright small large "
    "interior house home inside corner next there"
).split()
_CHARS = "abcdefghijklmnopqrstuvwxyz0123456789.,'-"

IMAGE_SIZE = 32
NUM_QUERY_TOKENS = 4


def build_tokenizer():
    """A T5 (Unigram, Metaspace) tokenizer over a small caption vocabulary, plus "<image>"."""
    from tokenizers import AddedToken
    from transformers import T5Tokenizer

    vocab = [("<pad>", 0.0), ("</s>", 0.0), ("<unk>", 0.0), ("\u2581", -2.0)]
    vocab += [("\u2581" + w, -5.0 - 0.01 * i) for i, w in enumerate(_WORDS)]
    vocab += [(c, -10.0) for c in _CHARS]
    vocab += [("\u2581" + c, -10.5) for c in _CHARS if c not in _WORDS]
    tok = T5Tokenizer(vocab=vocab, extra_ids=0, model_max_length=64)
    tok.add_tokens([AddedToken("<image>", normalized=False, special=True)], special_tokens=True)
    return tok


def build_opt_tokenizer():
    """A word-level tokenizer with OPT's conventions ("</s>" as BOS, prepended), plus "<image>"."""
    from tokenizers import AddedToken, Tokenizer, decoders, models, pre_tokenizers, processors
    from transformers import PreTrainedTokenizerFast

    vocab = {"<pad>": 0, "</s>": 1, "<unk>": 2}
    for w in _WORDS:
        vocab.setdefault(w, len(vocab))
    for c in _CHARS:
        vocab.setdefault(c, len(vocab))
    t = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    t.pre_tokenizer = pre_tokenizers.Whitespace()
    t.decoder = decoders.WordPiece(prefix="##")  # joins words with spaces
    t.post_processor = processors.TemplateProcessing(single="</s> $A", pair="</s> $A $B",
                                                     special_tokens=[("</s>", 1)])
    tok = PreTrainedTokenizerFast(tokenizer_object=t, bos_token="</s>", eos_token="</s>", pad_token="<pad>",
                                  unk_token="<unk>", model_max_length=64)
    tok.add_tokens([AddedToken("<image>", normalized=False, special=True)], special_tokens=True)
    return tok


def build_tiny_blip2(out_dir: str | Path, seed: int = 0, text_model: str = "t5") -> Path:
    """Write a tiny Blip2ForConditionalGeneration + Blip2Processor to `out_dir`; return the path.

    text_model "t5" (default) mirrors blip2-flan-t5-xxl (encoder-decoder: the output does not
    repeat the prompt); "opt" mirrors blip2-opt-* (decoder-only: the output starts with the prompt).
    """
    import torch
    from transformers import (
        Blip2Config, Blip2ForConditionalGeneration, Blip2Processor, Blip2QFormerConfig,
        Blip2VisionConfig, OPTConfig, T5Config,
    )
    from transformers.models.blip.image_processing_pil_blip import BlipImageProcessorPil

    from panogenpp.io import atomic_dir

    if text_model == "t5":
        tok = build_tokenizer()
        text = T5Config(vocab_size=len(tok), d_model=32, d_kv=16, d_ff=64, num_layers=1,
                        num_decoder_layers=1, num_heads=2, feed_forward_proj="gated-gelu",
                        pad_token_id=tok.pad_token_id, eos_token_id=tok.eos_token_id,
                        decoder_start_token_id=tok.pad_token_id, tie_word_embeddings=False)
    elif text_model == "opt":
        tok = build_opt_tokenizer()
        text = OPTConfig(vocab_size=len(tok), hidden_size=32, ffn_dim=64, num_hidden_layers=1,
                         num_attention_heads=2, word_embed_proj_dim=32, max_position_embeddings=64,
                         pad_token_id=tok.pad_token_id, bos_token_id=tok.bos_token_id,
                         eos_token_id=tok.eos_token_id)
    else:
        raise ValueError(f"text_model {text_model!r}: expected t5 or opt")
    image_token_id = tok.convert_tokens_to_ids("<image>")
    vision = Blip2VisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=1,
                               num_attention_heads=2, image_size=IMAGE_SIZE, patch_size=8)
    qformer = Blip2QFormerConfig(vocab_size=64, hidden_size=32, num_hidden_layers=1,
                                 num_attention_heads=2, intermediate_size=64,
                                 max_position_embeddings=64, cross_attention_frequency=1)
    config = Blip2Config(vision_config=vision.to_dict(), qformer_config=qformer.to_dict(),
                         text_config=text.to_dict(), num_query_tokens=NUM_QUERY_TOKENS,
                         image_token_index=image_token_id)
    torch.manual_seed(seed)
    model = Blip2ForConditionalGeneration(config).eval()
    gc = model.generation_config
    gc.eos_token_id = tok.eos_token_id
    gc.pad_token_id = tok.pad_token_id
    if text_model == "t5":
        gc.decoder_start_token_id = tok.pad_token_id
    # Random weights favour <pad> and repeat themselves; a trained checkpoint does neither, so
    # keep the tiny model's greedy output word-like (these live in its generation_config.json).
    gc.suppress_tokens = [tok.pad_token_id, tok.unk_token_id, image_token_id]
    gc.no_repeat_ngram_size = 1

    image_processor = BlipImageProcessorPil(
        size={"height": IMAGE_SIZE, "width": IMAGE_SIZE},
        image_mean=[0.48145466, 0.4578275, 0.40821073],
        image_std=[0.26862954, 0.26130258, 0.27577711],
    )
    processor = Blip2Processor(image_processor=image_processor, tokenizer=tok,
                               num_query_tokens=NUM_QUERY_TOKENS)
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as tmp:
        model.save_pretrained(tmp)
        processor.save_pretrained(tmp)
    return out_dir


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tools.tiny_blip2",
                                 description="Write a tiny offline BLIP-2 (T5 text model).")
    ap.add_argument("out_dir")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--text-model", choices=("t5", "opt"), default="t5")
    args = ap.parse_args(argv)
    print(build_tiny_blip2(args.out_dir, args.seed, args.text_model))


if __name__ == "__main__":
    main()

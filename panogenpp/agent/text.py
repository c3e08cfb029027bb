"""Instruction tokenizer: `bert-base-uncased` (an id or a local folder) for real runs; for the
embedded default a WordPiece vocabulary of the training instructions (`tokenizers` model, normaliser
and pre-tokeniser), saved as a transformers `BertTokenizerFast` folder, so both load through
`AutoTokenizer`."""

from __future__ import annotations

from pathlib import Path

from ..errors import PanogenError
from ..io import atomic_dir

SPECIAL = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]


def build_tokenizer(instructions: list[str], cfg: dict, out_dir,
                    source: str | Path = "the training annotations") -> None:
    """A lower-cased BERT WordPiece vocabulary for `instructions`, saved as a BertTokenizerFast folder
    at `out_dir` (atomically): the special tokens, every character seen (alone and as a "##"
    continuation, so that no word becomes [UNK]), then whole words by descending count (ties in
    alphabetical order) up to cfg['tokenizer']['vocab_size'] (default 1000), those seen at least
    `min_frequency` times (default 1).

    Not `tokenizers`' WordPieceTrainer: it gives another vocabulary in every process (hash-map
    order decides its merge ties, huggingface/tokenizers#1794), and with it every agent row of
    the tables. The instructions of the embedded default are templated, so their words fit the
    vocabulary whole; a word left out is split into characters."""
    from collections import Counter

    from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, processors
    from transformers import BertTokenizerFast

    if not instructions:
        raise PanogenError(f"{source}: no instructions to train the vocabulary on; check the train annotations")
    tcfg = cfg["tokenizer"]
    size, min_freq = int(tcfg["vocab_size"]), int(tcfg["min_frequency"])
    normalizer, pre = normalizers.BertNormalizer(lowercase=True), pre_tokenizers.BertPreTokenizer()
    counts = Counter(w for text in instructions for w, _ in pre.pre_tokenize_str(normalizer.normalize_str(text)))
    chars = sorted({c for w in counts for c in w})
    vocab = SPECIAL + chars + ["##" + c for c in chars]
    if len(vocab) > size:
        raise PanogenError(f"agent.tokenizer.vocab_size {size}: the instructions of {source} alone have {len(chars)} "
                           f"distinct characters, which need {len(vocab)} entries; raise vocab_size")
    known = set(vocab)
    words = [w for w, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])) if n >= min_freq and w not in known]
    vocab += words[:size - len(vocab)]
    tok = Tokenizer(models.WordPiece({t: i for i, t in enumerate(vocab)}, unk_token="[UNK]"))
    tok.normalizer, tok.pre_tokenizer, tok.decoder = normalizer, pre, decoders.WordPiece()
    cls, sep = tok.token_to_id("[CLS]"), tok.token_to_id("[SEP]")
    tok.post_processor = processors.TemplateProcessing(single="[CLS] $A [SEP]", pair="[CLS] $A [SEP] $B [SEP]",
                                                       special_tokens=[("[CLS]", cls), ("[SEP]", sep)])
    fast = BertTokenizerFast(tokenizer_object=tok, do_lower_case=True,
                             model_max_length=int(tcfg["max_length"]))
    with atomic_dir(out_dir) as tmp:
        fast.save_pretrained(tmp)


def load_tokenizer(name_or_dir, max_length: int):
    """A transformers fast tokenizer from a folder or model id; truncates to `max_length`."""
    from transformers import AutoTokenizer

    try:
        tok = AutoTokenizer.from_pretrained(str(name_or_dir))
    except (OSError, ValueError) as exc:
        raise PanogenError(f"tokenizer {str(name_or_dir)!r}: cannot be loaded ({str(exc).splitlines()[0]}); "
                           "run the tokenizer rule or give a local folder / an offline model id") from None
    tok.model_max_length = int(max_length)
    return tok


def encode(tokenizer, texts: list[str], max_length: int, keep_end: bool = False):
    """(input_ids, attention_mask) long tensors, padded to the batch's longest; a text longer than
    max_length loses its end, or with keep_end its beginning (a dialog's latest turns matter most)."""
    side, tokenizer.truncation_side = tokenizer.truncation_side, "left" if keep_end else "right"
    try:
        out = tokenizer(list(texts), padding=True, truncation=True, max_length=max_length, return_tensors="pt")
    finally:
        tokenizer.truncation_side = side
    return out["input_ids"], out["attention_mask"]

"""Instruction tokenizer: `bert-base-uncased` (an id or a local folder) for real runs; for the
embedded default a WordPiece vocabulary trained on the training instructions with `tokenizers`,
saved as a transformers `BertTokenizerFast` folder, so both load through `AutoTokenizer`."""

from __future__ import annotations

from ..errors import PanogenError
from ..io import atomic_dir

SPECIAL = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]


def build_tokenizer(instructions: list[str], cfg: dict, out_dir) -> None:
    """Train a lower-cased BERT WordPiece vocabulary (cfg['tokenizer']['vocab_size'], default 1000)
    on `instructions` and save it as a BertTokenizerFast folder at `out_dir` (atomically)."""
    from tokenizers import Tokenizer, decoders, models, normalizers, pre_tokenizers, processors, trainers
    from transformers import BertTokenizerFast

    if not instructions:
        raise PanogenError("build_tokenizer: no instructions to train the vocabulary on; check the train annotations")
    tcfg = cfg.get("tokenizer", {})
    tok = Tokenizer(models.WordPiece(unk_token="[UNK]"))
    tok.normalizer = normalizers.BertNormalizer(lowercase=True)
    tok.pre_tokenizer = pre_tokenizers.BertPreTokenizer()
    tok.decoder = decoders.WordPiece()
    trainer = trainers.WordPieceTrainer(vocab_size=int(tcfg.get("vocab_size", 1000)), special_tokens=SPECIAL,
                                        min_frequency=int(tcfg.get("min_frequency", 1)))
    tok.train_from_iterator(sorted(instructions), trainer)  # sorted: the same vocabulary from any order
    cls, sep = tok.token_to_id("[CLS]"), tok.token_to_id("[SEP]")
    tok.post_processor = processors.TemplateProcessing(single="[CLS] $A [SEP]", pair="[CLS] $A [SEP] $B [SEP]",
                                                       special_tokens=[("[CLS]", cls), ("[SEP]", sep)])
    fast = BertTokenizerFast(tokenizer_object=tok, do_lower_case=True,
                             model_max_length=int(tcfg.get("max_length", 80)))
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


def encode(tokenizer, texts: list[str], max_length: int):
    """(input_ids, attention_mask) long tensors, padded to the batch's longest."""
    out = tokenizer(list(texts), padding=True, truncation=True, max_length=max_length, return_tensors="pt")
    return out["input_ids"], out["attention_mask"]

"""Extra pre-training instructions in DUET's pre-training layout, as its pretrain_src/data/dataset.py
reads R2R_train_enc.jsonl and PREVALENT's R2R_prevalent_aug_train_enc.jsonl (r2r_pretrain.json):
JSON Lines, one instruction per line, each an object with

    instr_id (str), scan (str), path (viewpoint ids, the start first), heading (radians),
    instr_encoding (the instruction's token ids, [CLS] ... [SEP], bert-base-uncased's in DUET's files)

The ids are decoded with the agent's tokenizer into the episode's instruction, which the agent
encodes again as it encodes every instruction; the files only fit a run whose tokenizer made them
(configs/real.yaml: bert-base-uncased)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import PanogenError
from ..mp3d import load_graph, load_scans

LAYOUT = ("extra instructions are JSON Lines in DUET's pre-training layout (one object per line with "
          "instr_id, scan, path, heading, instr_encoding)")


def _field_error(path, line: int, field: str, problem: str) -> PanogenError:
    return PanogenError(f"{path}: line {line}: field '{field}' {problem}; {LAYOUT}")


def load_extra_instructions(path, connectivity_dir, tokenizer) -> list[dict]:
    """The episodes of one extra-instructions file ({instr_id, scan, path, heading, instruction}),
    every line checked: its fields, its scan, its viewpoints and their connection, its token ids."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise PanogenError(f"{path}: file not found; put the file there or remove it from "
                           "agent.pretrain.extra_instructions") from None
    except UnicodeDecodeError:
        raise PanogenError(f"{path}: not UTF-8 text; {LAYOUT}") from None
    scans = set(load_scans(Path(connectivity_dir) / "scans.txt"))
    vocab = len(tokenizer)
    episodes = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            item = json.loads(line)
        except json.JSONDecodeError:
            item = None
        if not isinstance(item, dict):
            raise PanogenError(f"{path}: line {n}: not a JSON object; {LAYOUT}")
        for field, kind in (("instr_id", str), ("scan", str), ("path", list), ("heading", (int, float)),
                            ("instr_encoding", list)):
            if field not in item:
                raise _field_error(path, n, field, "is missing")
            if not isinstance(item[field], kind) or isinstance(item[field], bool):
                want = getattr(kind, "__name__", "a number")
                raise _field_error(path, n, field, f"is {type(item[field]).__name__}, not {want}")
        if not math.isfinite(item["heading"]):
            raise _field_error(path, n, "heading", "is not finite")
        if item["scan"] not in scans:
            raise _field_error(path, n, "scan", f"{item['scan']!r} is not in {Path(connectivity_dir) / 'scans.txt'}")
        graph = load_graph(connectivity_dir, item["scan"])
        nodes = item["path"]
        if not nodes:
            raise _field_error(path, n, "path", "is empty")
        for k, vp in enumerate(nodes):
            if not isinstance(vp, str) or vp not in graph.viewpoints:
                raise _field_error(path, n, f"path[{k}]", f"{vp!r} is not an included viewpoint of scan {item['scan']}")
            if k and vp not in graph.neighbours(nodes[k - 1]):  # the agent walks the path edge by edge
                raise _field_error(path, n, f"path[{k}]", f"{vp!r} is not a neighbour of path[{k - 1}]")
        ids = item["instr_encoding"]
        bad = [t for t in ids if not isinstance(t, int) or isinstance(t, bool) or not 0 <= t < vocab]
        if not ids or bad:
            raise _field_error(path, n, "instr_encoding",
                               "is empty" if not ids else f"holds {bad[0]!r}, not a token id of the agent's "
                               f"tokenizer (0..{vocab - 1}); use files encoded with agent.tokenizer.name")
        episodes.append({"instr_id": item["instr_id"], "scan": item["scan"], "path": list(nodes),
                         "heading": float(item["heading"]),
                         "instruction": tokenizer.decode(ids, skip_special_tokens=True)})
    if not episodes:
        raise PanogenError(f"{path}: no instructions; {LAYOUT}")
    return episodes

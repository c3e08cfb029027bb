"""Caption JSONL files: one line per view, `{"scan", "viewpoint", "view", "caption"}`.

A captioning job appends to `{out}.partial` (flushed and fsynced per batch). A kill can cut the
last line short; that line carries no newline and is dropped on restart (its view is captioned
again). Any other bad line is corruption: it stops the job with the file and line number, and the
file is left exactly as it is.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..errors import PanogenError, check_id, rebuild_command
from ..io import atomic_path

N_VIEWS = 36
FIELDS = ("scan", "viewpoint", "view", "caption")


def partial_path(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".partial")


def dumps(record: dict) -> str:
    """One line (no newline) with the fields in a fixed order: equal records, equal bytes."""
    return json.dumps({k: record[k] for k in FIELDS}, ensure_ascii=False)


def make_record(scan: str, viewpoint: str, view: int, caption: str) -> dict:
    return {"scan": scan, "viewpoint": viewpoint, "view": int(view), "caption": caption}


def _check_record(obj, path: Path, lineno: int) -> dict:
    where = f"{path}: line {lineno}"
    if not isinstance(obj, dict) or set(obj) != set(FIELDS):
        raise PanogenError(f"{where}: expected an object with keys {', '.join(FIELDS)}; "
                           "the file is corrupt: delete it to caption this scan again")
    ok = (isinstance(obj["scan"], str) and isinstance(obj["viewpoint"], str)
          and isinstance(obj["view"], int) and not isinstance(obj["view"], bool)
          and 0 <= obj["view"] < N_VIEWS and isinstance(obj["caption"], str))
    if not ok:
        raise PanogenError(f"{where}: bad field types (scan/viewpoint/caption strings, view an int "
                           f"0..{N_VIEWS - 1}); the file is corrupt: delete it to caption this scan again")
    check_id(obj["scan"], "scan", where)  # ids become paths ({views}/{scan}/{viewpoint}/) and keys
    check_id(obj["viewpoint"], "viewpoint", where)
    if not obj["caption"].strip():  # an adapter trained on it learns from no text
        raise PanogenError(f"{where}: view {obj['view']} of viewpoint {obj['viewpoint']} has a blank caption; "
                           f"{recaption_hint(path)}")
    return obj


def parse(path: str | Path, allow_truncated_tail: bool = False) -> tuple[list[dict], int]:
    """Records of a JSONL file and the byte length of its complete lines.

    With `allow_truncated_tail`, a last line without a newline (a write cut short by a kill) is
    dropped; the returned length then excludes it. Any other unparsable line raises PanogenError
    naming the file and the line number.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise PanogenError(f"{path}: cannot read ({exc.strerror})") from None
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    good = len(data)
    if tail:
        if not allow_truncated_tail:
            raise PanogenError(f"{path}: line {len(lines) + 1} is cut short (no newline at the end); "
                               "the file is corrupt: delete it to caption this scan again")
        good = len(data) - len(tail)
    records = []
    for i, raw in enumerate(lines, start=1):
        try:
            obj = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise PanogenError(f"{path}: line {i} is not valid JSON; the file is corrupt: "
                               "delete it to caption this scan again") from None
        records.append(_check_record(obj, path, i))
    return records, good


def recaption_hint(path: str | Path) -> str:
    """The fix for a caption file that lacks a view's caption (errors.rebuild_command)."""
    return (f"caption the scan again: {rebuild_command(path)}, "
            "or python -m panogenpp.captions into the same --out; then rerun your command")


def read_captions(path: str | Path) -> list[dict]:
    """The records of a finished caption file, in file order."""
    path = Path(path)
    if not path.is_file():
        raise PanogenError(f"{path}: caption file not found; run the captions rule first")
    records = parse(path)[0]
    if not records:  # every scan has an included viewpoint, so a finished file holds 36 captions or more
        raise PanogenError(f"{path}: no captions (an empty file); {recaption_hint(path)}")
    return records


class PartialWriter:
    """Appends lines to a partial file; each `write` is flushed and fsynced before it returns."""

    def __init__(self, path: str | Path, keep_bytes: int | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if keep_bytes is not None and self.path.exists() and self.path.stat().st_size > keep_bytes:
            # drop a line cut short by a kill, so the next line starts on its own
            with open(self.path, "r+b") as f:
                f.truncate(keep_bytes)
                f.flush()
                os.fsync(f.fileno())
        self._f = open(self.path, "ab")

    def write(self, records: list[dict]) -> None:
        if not records:
            return
        self._f.write("".join(dumps(r) + "\n" for r in records).encode("utf-8"))
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_final(path: str | Path, records: list[dict]) -> None:
    """Write the complete file atomically (records already in their final order)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write("".join(dumps(r) + "\n" for r in records).encode("utf-8"))
            f.flush()
            os.fsync(f.fileno())


__all__ = ["parse", "read_captions", "recaption_hint", "partial_path", "dumps", "make_record", "PartialWriter",
           "write_final"]

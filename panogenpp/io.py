"""Atomic writes: every output is complete or absent."""

from __future__ import annotations

import glob
import hashlib
import json
import os
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside `path`; rename it onto `path` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def atomic_dir(path: str | Path):
    """Yield a temporary directory beside `path`; it replaces `path` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_stale_temps(paths) -> list[Path]:
    """Delete the temporaries atomic_path/atomic_dir left beside each of `paths` when a process was
    killed mid-write (SIGKILL skips their clean-up); returns what was removed. Only the job that
    writes a path calls this, so no other writer's temporary is touched."""
    removed = []
    for path in map(Path, paths):
        for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
            shutil.rmtree(tmp) if tmp.is_dir() and not tmp.is_symlink() else tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def progress_bar(iterable=None, *, progress: bool, **kwargs):
    """tqdm's bar, drawn on a terminal only (tqdm's disable=None): in a rule's log or a pipe its
    redraws are noise, and a bar stopped by an error would stand before the error's one line."""
    from tqdm import tqdm

    return tqdm(iterable, disable=None if progress else True, **kwargs)


LIBRARY_BARS = (("huggingface_hub.utils", "disable_progress_bars"),
                ("transformers.utils.logging", "disable_progress_bar"),
                ("diffusers.utils.logging", "disable_progress_bar"))


def library_bars_on_terminal_only() -> None:
    """The model libraries' own bars (transformers' "Loading weights", diffusers' "Loading pipeline
    components") follow progress_bar's rule. huggingface_hub reads HF_HUB_DISABLE_PROGRESS_BARS on
    import and transformers follows it; diffusers does not, so its loaders call this again once it
    is imported. A user's own HF_HUB_DISABLE_PROGRESS_BARS stands."""
    if sys.stderr.isatty():
        return
    os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")
    if os.environ["HF_HUB_DISABLE_PROGRESS_BARS"] == "1":
        for module, disable in LIBRARY_BARS:
            if module in sys.modules:
                getattr(sys.modules[module], disable)()


def write_json(path: str | Path, obj, indent: int | None = None) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=indent) + "\n")


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_torch(path: str | Path, obj) -> None:
    """torch.save through a file object: the archive's folder is then torch's fixed 'archive', not
    the random temporary's name, so the same state gives the same bytes."""
    import torch

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        torch.save(obj, f)


STAGE_MARK = ".fingerprint"


def claim_partial(partial: str | Path, mark: str | Path, fingerprint: str) -> None:
    """Make `partial` (a staging file or folder) this run's: one whose `mark` holds another run's
    fingerprint, or none, is removed first (its items must not be resumed); then `mark` holds ours."""
    partial, mark = Path(partial), Path(mark)
    if partial.exists() and not (mark.is_file() and mark.read_text() == fingerprint):
        print(f"{partial}: left by a run with other settings or inputs; starting again", file=sys.stderr)
        shutil.rmtree(partial) if partial.is_dir() else partial.unlink()
    if not (mark.is_file() and mark.read_text() == fingerprint):
        write_text(mark, fingerprint)


def partial_dir(final: str | Path, fingerprint: str) -> Path:
    """Staging folder for a long job's per-item outputs: not a declared output, so it survives
    a kill (and Snakemake's clean-up of incomplete outputs) and the restarted job resumes. It holds
    the run's fingerprint (run_fingerprint); one left by a run with other settings or inputs is
    emptied first, so a job never resumes another run's items."""
    stage = partial_path(final)
    claim_partial(stage, stage / STAGE_MARK, fingerprint)
    return stage


def partial_path(final: str | Path) -> Path:
    """The staging folder's name for `final` (partial_dir)."""
    final = Path(final)
    return final.parent / f".{final.name}.partial"


def commit_dir(partial: str | Path, final: str | Path) -> None:
    """Move a finished staging folder onto its final name (without its fingerprint)."""
    final = Path(final)
    (Path(partial) / STAGE_MARK).unlink(missing_ok=True)
    if final.exists():
        shutil.rmtree(final)
    os.replace(partial, final)


def run_fingerprint(settings: dict, **inputs) -> str:
    """A hash of a run's settings and its input files (for every path in `inputs`, nested in dicts
    or lists, each file's path, size and mtime; folders recursively): equal for the same run,
    different once an input was rewritten. Other values in `inputs` count as settings. In folders,
    names starting with "." are skipped: the temp files and staging folders of writes in progress
    (atomic_path, atomic_dir, partial_dir), which another job may rename while this one looks."""
    def ident(v):
        if isinstance(v, dict):
            return {str(k): ident(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [ident(x) for x in v]
        if isinstance(v, (str, Path)) and Path(v).exists():
            p = Path(v)
            files = sorted(f for f in p.rglob("*") if f.is_file() and not any(
                part.startswith(".") for part in f.relative_to(p).parts)) if p.is_dir() else [p]
            return [[str(f), f.stat().st_size, f.stat().st_mtime_ns] for f in files]
        return v
    return hashlib.sha256(json.dumps([settings, ident(inputs)], sort_keys=True, default=str).encode()).hexdigest()

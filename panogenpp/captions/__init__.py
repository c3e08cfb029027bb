"""Captions of the 36 views of every panorama (rule `captions`).

    views:  {views_dir}/{scan}/{viewpoint}/{ix}.png (or .jpg), ix = 0..35
    output: {out_dir}/{scan}.jsonl, one line per view {"scan", "viewpoint", "view", "caption"},
            viewpoints sorted, views 0..35; and optionally PanoGen's captions.json
            {"{scan}_{viewpoint}_{view}": [caption]}.

Two backends behind one interface (`Captioner.caption(items) -> list[str]`):
    world  captions written from the procedural world's per-view metadata (panogenpp.captions.world)
    blip2  transformers BLIP-2 from a model id or a local folder (panogenpp.captions.blip2)

`caption_scan` is resumable: it appends finished batches to `{out}.partial`, keeps them on restart
(a line cut short by a kill is dropped and its view captioned again), captions only what is
missing, and writes `{out}` atomically at the end.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from ..errors import PanogenError, check_id, rebuild_command
from ..views import rebuild_views
from ..io import claim_partial, progress_bar, run_fingerprint, write_json, write_text
from .jsonl import (N_VIEWS, PartialWriter, make_record, parse, partial_path, read_captions, recaption_hint,
                    write_final)

IMAGE_EXTS = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class ViewItem:
    scan: str
    viewpoint: str
    view: int
    image_path: Path


class Captioner(Protocol):
    """`caption` returns one caption per item, in order. An optional `prepare(scan)` is called
    before a scan's first batch (to check its inputs before the progress bar starts)."""

    def caption(self, items: list[ViewItem]) -> list[str]: ...


def load_image(path: str | Path):
    """An RGB PIL image, or one PanogenError naming the file and the fix."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            im.load()
            return im.convert("RGB")
    except FileNotFoundError:
        raise PanogenError(f"{path}: view image not found; {rebuild_views(path.parent.parent)}") from None
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise PanogenError(f"{path}: corrupt view image ({why}); {rebuild_views(path.parent.parent)}") from None


def list_scans(views_dir: str | Path) -> list[str]:
    """Every scan folder in the views folder, sorted."""
    d = Path(views_dir)
    if not d.is_dir():
        raise PanogenError(f"{d}: views folder not found; run the views rule first")
    scans = sorted(p.name for p in d.iterdir() if p.is_dir() and not p.name.startswith("."))
    for s in scans:
        check_id(s, "scan", d / s)
    if not scans:
        raise PanogenError(f"{d}: no scan folders in the views folder; run the views rule first")
    return scans


def list_views(views_dir: str | Path, scan: str) -> list[ViewItem]:
    """The 36 views of every viewpoint of a scan, viewpoints sorted, views 0..35."""
    d = Path(views_dir) / check_id(scan, "scan", Path(views_dir))
    if not d.is_dir():
        raise PanogenError(f"{d}: views of scan {scan} not found; run the views rule for this scan")
    viewpoints = sorted(p.name for p in d.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not viewpoints:
        raise PanogenError(f"{d}: no viewpoint folders; {rebuild_views(d)}")
    items = []
    for vp in viewpoints:
        check_id(vp, "viewpoint", d / vp)
        for ix in range(N_VIEWS):
            path = next((d / vp / f"{ix}{ext}" for ext in IMAGE_EXTS if (d / vp / f"{ix}{ext}").is_file()), None)
            if path is None:
                raise PanogenError(f"{d / vp / f'{ix}.png'}: view image not found; {rebuild_views(d)}")
            items.append(ViewItem(scan, vp, ix, path))
    return items


def view_captions(views_dir: str | Path, caption_files) -> list[tuple[ViewItem, str]]:
    """Every view of the caption files' scans (list_views) with its caption. A view without one is
    an error naming the file and the command that mends it, not a view fewer downstream."""
    captions: dict[tuple[str, str, int], str] = {}
    source: dict[str, str | Path] = {}  # the file a scan's captions came from, for the error
    for f in caption_files:
        for rec in read_captions(f):
            captions[(rec["scan"], rec["viewpoint"], rec["view"])] = rec["caption"]
            source.setdefault(rec["scan"], f)
    out = []
    for scan, f in source.items():
        for item in list_views(views_dir, scan):
            caption = captions.get((scan, item.viewpoint, item.view))
            if caption is None:
                raise PanogenError(f"{f}: no caption for scan {scan} viewpoint {item.viewpoint} view {item.view}; "
                                   f"{recaption_hint(f)}")
            out.append((item, caption))
    return out


def make_captioner(c: dict, seed: int, data_dir: str | None) -> Captioner:
    """A captioner from the `captions` config section."""
    backend = c["backend"]
    if backend == "world":
        from .world import WorldCaptioner

        return WorldCaptioner(data_dir, seed, prompt=c["prompt"])
    if backend == "blip2":
        from .blip2 import Blip2Captioner

        return Blip2Captioner(c["model"], prompt=c["prompt"], batch_size=c["batch_size"], dtype=c["dtype"],
                              device=c["device"], max_new_tokens=c["max_new_tokens"],
                              min_new_tokens=c["min_new_tokens"], num_beams=c["num_beams"],
                              prepend_prompt=c["prepend_prompt"])
    raise PanogenError(f"captions.backend: {backend!r} is not one of world, blip2")


def captioner_fingerprint(c: dict, seed: int, data_dir: str | None, scan: str) -> str:
    """What makes one scan's captions (not batch size or device): a partial file resumes only under
    the same."""
    settings = {"seed": seed, **{k: v for k, v in c.items() if k not in ("batch_size", "device", "splits")}}
    # the world backend reads the scan's world metadata (not the other scans', which other jobs may
    # be writing); BLIP-2 reads only the views
    if c["backend"] != "world":
        return run_fingerprint(settings, data_dir=None)  # as before: a BLIP-2 partial file still resumes
    from ..world.build import scan_paths

    return run_fingerprint(settings, world_metadata=scan_paths(data_dir, scan)["metadata"])


def caption_scan(captioner: Captioner, scan: str, views_dir: str | Path, out_jsonl: str | Path,
                 batch_size: int, progress: bool = True, fingerprint: str | None = None) -> dict:
    """Caption every view of a scan into `out_jsonl`, resuming from `{out_jsonl}.partial`.

    fingerprint (captioner_fingerprint): kept beside the partial file, which is only resumed
    by a run with the same one (another model's captions are not mixed in), and beside the
    finished file (`{out_jsonl}.fingerprint`), whose captions are kept only by the same run:
    an existing file of another captioner is captioned again.
    Returns {"scan", "views", "done_before", "captioned"}.
    """

    items = list_views(views_dir, scan)
    out = Path(out_jsonl)
    part = partial_path(out)
    mark = part.with_name(part.name + ".fingerprint")
    final_mark = out.with_name(out.name + ".fingerprint")
    if fingerprint is not None:
        claim_partial(part, mark, fingerprint)
    stale = fingerprint is not None and out.exists() and not (
        final_mark.is_file() and final_mark.read_text() == fingerprint)
    if stale:
        print(f"{out}: written by another captioner or settings; captioning it again", file=sys.stderr)
    batch_size = max(1, int(batch_size))
    done: dict[tuple[str, int], dict] = {}
    final_records = None
    keep = None
    # Read everything first: a corrupt file stops the job before anything is written.
    if out.exists() and not stale:
        final_records = parse(out)[0]
        sources = [(out, final_records)]
    else:
        sources = []
    if part.exists():
        recs, keep = parse(part, allow_truncated_tail=True)
        sources.append((part, recs))
    for path, recs in sources:
        for r in recs:
            if r["scan"] != scan:
                raise PanogenError(f"{path}: holds captions of scan {r['scan']}, not {scan}; "
                                   "delete it or give the right output path")
            done[(r["viewpoint"], r["view"])] = r
    todo = [it for it in items if (it.viewpoint, it.view) not in done]
    counts = {"scan": scan, "views": len(items), "done_before": len(items) - len(todo), "captioned": len(todo)}
    if todo and counts["done_before"]:  # in the log: a resumed job says where it starts again
        print(f"captions {scan}: resuming with {counts['done_before']} of {len(items)} views done before",
              file=sys.stderr)
    if todo and hasattr(captioner, "prepare"):
        captioner.prepare(scan)  # e.g. the world backend loads (and checks) the scan's metadata
    if todo:
        with PartialWriter(part, keep_bytes=keep) as w, \
                progress_bar(total=len(items), initial=counts["done_before"], desc=f"captions {scan}",
                             progress=progress) as bar:
            for i in range(0, len(todo), batch_size):
                batch = todo[i:i + batch_size]
                caps = captioner.caption(batch)
                if len(caps) != len(batch) or not all(isinstance(c, str) for c in caps):
                    raise RuntimeError(f"captioner returned {len(caps)} captions for {len(batch)} views")
                blank = next((it for it, c in zip(batch, caps) if not c.strip()), None)
                if blank is not None:  # stopped here, before it is written: the finished captions stay
                    raise PanogenError(f"{views_dir}: the captioner's caption of view {blank.view} of viewpoint "
                                       f"{blank.viewpoint} of scan {scan} is blank; a caption model must say something "
                                       "(check captions.model, captions.prompt and captions.min_new_tokens)")
                recs = [make_record(it.scan, it.viewpoint, it.view, c) for it, c in zip(batch, caps)]
                w.write(recs)
                for r in recs:
                    done[(r["viewpoint"], r["view"])] = r
                bar.update(len(batch))
    records = [done[(it.viewpoint, it.view)] for it in items]
    if records != final_records:
        write_final(out, records)
    if fingerprint is not None and not (final_mark.is_file() and final_mark.read_text() == fingerprint):
        write_text(final_mark, fingerprint)  # after the captions: a kill between leaves them stale, not wrong
    part.unlink(missing_ok=True)
    mark.unlink(missing_ok=True)
    return counts


def export_captions_json(jsonl_paths, out_json: str | Path) -> dict:
    """PanoGen's captions.json: {"{scan}_{viewpoint}_{view}": [caption]}, in file order."""
    merged: dict[str, list[str]] = {}
    first: dict[str, str] = {}  # where a key's caption came from, for the error
    for p in jsonl_paths:
        for line, r in enumerate(read_captions(p), start=1):
            key = f"{r['scan']}_{r['viewpoint']}_{r['view']}"
            if key in merged and merged[key] != [r["caption"]]:
                raise PanogenError(f"{p}: line {line}: {key} is captioned twice, differently (first at {first[key]}); "
                                   f"give each scan's caption file once,"
                                   f" or caption the scan again: {rebuild_command(p)}")
            merged[key] = [r["caption"]]
            first.setdefault(key, f"line {line} of {p}")
    write_json(out_json, merged)
    return merged


__all__ = [
    "ViewItem", "Captioner", "make_captioner", "caption_scan", "captioner_fingerprint", "export_captions_json",
    "read_captions", "recaption_hint", "view_captions",
    "list_views", "list_scans", "load_image",
]

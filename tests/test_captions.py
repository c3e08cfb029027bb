"""Captions: world backend, BLIP-2 backend (tiny offline model), resumable JSONL, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from panogenpp.captions import (
    caption_scan, export_captions_json, list_views, make_captioner, read_captions,
)
from panogenpp.captions.blip2 import compose, strip_prompt
from panogenpp.captions.jsonl import parse, partial_path
from tools.tiny_blip2 import build_tiny_blip2
from panogenpp.captions.world import colour_name, view_objects, view_room, world_caption
from panogenpp.config import load_config
from panogenpp.errors import PanogenError
from panogenpp.seeding import rng as make_rng

ROOT = Path(__file__).resolve().parents[1]
SCAN = "scanA"
PROMPT = "a photo of"
CAPTIONS = load_config()["captions"]  # config.yaml's captions section: every key the library reads
WORLD = {**CAPTIONS, "backend": "world"}


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """The tiny model is too small to gain from threads; one thread keeps numerics identical
    between this process and the CLI subprocesses (OMP_NUM_THREADS=1 there)."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", HF_HUB_OFFLINE="1",
               TRANSFORMERS_OFFLINE="1")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def make_views(root: Path, scan: str, viewpoints, size=(16, 12), seed=0):
    """{root}/{scan}/{vp}/{0..35}.png with random colours."""
    g = np.random.default_rng(seed)
    for vp in viewpoints:
        d = root / scan / vp
        d.mkdir(parents=True, exist_ok=True)
        for ix in range(36):
            arr = g.integers(0, 256, (size[1], size[0], 3), dtype=np.uint8)
            Image.fromarray(arr).save(d / f"{ix}.png")
    return root


MATERIALS = {
    "wall": {"kind": "paint", "rgb": [0.2, 0.6, 0.25]},       # green paint
    "floor": {"kind": "wood", "rgb": [0.46, 0.31, 0.2]},      # wooden floor
    "floor_wet": {"kind": "tile", "rgb": [0.9, 0.9, 0.9]},    # white tiles
    "fabric": {"kind": "fabric", "rgb": [0.2, 0.3, 0.8]},     # blue sofa
    "fabric2": {"kind": "fabric", "rgb": [0.8, 0.2, 0.2]},
    "bedding": {"kind": "fabric", "rgb": [0.95, 0.95, 0.95]},
}


def view_meta(ix: int) -> dict:
    """Hand-made per-view metadata with the layout of panogenpp.world.build._house_meta."""
    if ix % 3 == 0:   # a kitchen view: the sink is the most visible object; light is structural
        return {"view": ix, "room": "kitchen",
                "objects": {"light": 0.5, "wall": 0.3, "floor": 0.2, "sink": 0.12, "stove": 0.08, "door": 0.02},
                "rooms": {"kitchen": 1.0}}
    if ix % 3 == 1:   # a doorway view from the kitchen that mostly shows the living room
        return {"view": ix, "room": "kitchen",
                "objects": {"wall": 0.4, "floor": 0.3, "sofa": 0.15, "tv": 0.05, "sink": 0.01},
                "rooms": {"kitchen": 0.2, "living room": 0.8}}
    return {"view": ix, "room": "kitchen",          # looking up: nothing but structure
            "objects": {"wall": 0.5, "ceiling": 0.5}, "rooms": {"kitchen": 1.0}}


def write_metadata(data_dir: Path, scan: str, viewpoints) -> Path:
    path = data_dir / "v1" / "scans" / scan / "world_metadata.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"scan": scan, "style": {"family": "warm", "materials": MATERIALS},
            "views": {vp: [view_meta(ix) for ix in range(36)] for vp in viewpoints}}
    path.write_text(json.dumps(meta))
    return path


@pytest.fixture()
def world_setup(tmp_path):
    vps = ["vpB", "vpA"]  # deliberately unsorted on disk
    views = make_views(tmp_path / "views", SCAN, vps)
    data = tmp_path / "data"
    write_metadata(data, SCAN, vps)
    return views, data


class Counting:
    """Wraps a captioner and counts the views it captions."""

    def __init__(self, inner):
        self.inner, self.n = inner, 0

    def caption(self, items):
        self.n += len(items)
        return self.inner.caption(items)


@pytest.fixture(scope="module")
def tiny_t5(tmp_path_factory):
    return build_tiny_blip2(tmp_path_factory.mktemp("models") / "blip2-tiny-t5", seed=0)


def blip_cfg(model, batch_size=4, **kw):
    return {**CAPTIONS, "backend": "blip2", "model": str(model), "prompt": PROMPT, "batch_size": batch_size,
            "dtype": "float32", "device": "cpu", "max_new_tokens": 8, **kw}


# ---------------------------------------------------------------- world backend

def test_colour_names():
    assert colour_name([0.2, 0.6, 0.25]) == "green"
    assert colour_name([0.95, 0.95, 0.95]) == "white"
    assert colour_name([0.5, 0.5, 0.5]) == "grey"
    assert colour_name([0.05, 0.05, 0.05]) == "black"
    assert colour_name([0.2, 0.3, 0.8]) == "blue"
    assert colour_name([0.46, 0.31, 0.2]) == "brown"      # a wood tone
    assert colour_name([0.76, 0.72, 0.55]) == "beige"     # a warm-family wall
    assert colour_name([0.85, 0.1, 0.1]) == "red"
    assert colour_name([0.6, 0.3, 0.75]) == "purple"


def test_room_and_objects_rules():
    kitchen, doorway, up = view_meta(0), view_meta(1), view_meta(2)
    assert view_room(kitchen) == "kitchen"
    assert view_room(doorway) == "living room"  # own room seen by 0.2 < 0.5, next room by 0.8
    assert view_objects(kitchen) == ["sink", "stove", "door"]  # light/wall/floor dropped, by fraction
    assert view_objects(up) == []


def test_world_caption_names_room_and_most_visible_object():
    style = {"materials": MATERIALS}
    for seed in range(30):
        for ix, room, obj in [(0, "kitchen", "sink"), (1, "living room", "sofa")]:
            cap = world_caption(view_meta(ix), style, make_rng(seed, "captions", SCAN, "vp", ix), PROMPT)
            assert cap.startswith("a photo of "), cap
            assert room in cap and obj in cap, cap
            assert "light" not in cap and "ceiling" not in cap, cap
        cap = world_caption(view_meta(1), style, make_rng(seed, "x"), PROMPT)
        assert "kitchen" not in cap  # the doorway view is captioned as the room it shows
        cap = world_caption(view_meta(2), style, make_rng(seed, "y"), PROMPT)
        assert cap.startswith("a photo of ") and "kitchen" in cap and " a sink" not in cap


def test_world_caption_materials_follow_style():
    """Sometimes the house style shows up: green painted walls, a wooden floor, white kitchen tiles."""
    style = {"materials": MATERIALS}
    caps = [world_caption(view_meta(0), style, make_rng(s, "m"), PROMPT) for s in range(60)]
    text = " | ".join(caps)
    assert "green walls" in text
    assert "a white tiled floor" in text        # a kitchen floor uses the floor_wet material
    assert "wooden floor" not in text           # ... not the living-room floor
    assert any("walls" not in c and "floor" not in c for c in caps)  # only sometimes
    living = " | ".join(world_caption(view_meta(1), style, make_rng(s, "m"), PROMPT) for s in range(60))
    assert "a wooden floor" in living and "blue sofa" in living
    tiled = {"materials": {**MATERIALS, "wall": {"kind": "tile", "rgb": [0.9, 0.9, 0.9]}}}
    assert "tiled walls" in " | ".join(world_caption(view_meta(0), tiled, make_rng(s, "m"), PROMPT) for s in range(60))


def test_world_caption_materials_follow_room_finishes():
    """A house with room finishes (world.room_finishes) describes each room's own walls and floor;
    a room type without a finish keeps the house's walls and, if wet, the floor_wet tiles."""
    style = {"materials": {**MATERIALS, "wallpaper": {"kind": "wallpaper", "rgb": [0.8, 0.2, 0.2]},
                           "carpet": {"kind": "fabric", "rgb": [0.2, 0.3, 0.8]}},
             "finishes": {"bedroom": {"wall": "wallpaper", "floor": "carpet"}}}
    bedroom = {"view": 0, "room": "bedroom", "objects": {"wall": 0.4, "floor": 0.3, "bed": 0.1},
               "rooms": {"bedroom": 1.0}}
    text = " | ".join(world_caption(bedroom, style, make_rng(s, "f"), PROMPT) for s in range(60))
    assert "red wallpapered walls" in text and "a blue carpet" in text
    assert "green walls" not in text and "wooden floor" not in text
    kitchen = " | ".join(world_caption(view_meta(0), style, make_rng(s, "f"), PROMPT) for s in range(60))
    assert "a white tiled floor" in kitchen and "green walls" in kitchen


def test_world_captions_deterministic_and_varied(world_setup):
    views, data = world_setup
    items = list_views(views, SCAN)
    a = make_captioner(WORLD, 7, str(data)).caption(items)
    b = make_captioner(WORLD, 7, str(data)).caption(items)
    c = make_captioner(WORLD, 8, str(data)).caption(items)
    assert a == b
    assert a != c
    assert all(x.startswith("a photo of ") for x in a)
    first = a[:36]
    assert len(set(first)) >= 12  # 36 views of one panorama, only 3 distinct metadata records
    templates = {x.split(" ")[4] for x in first}  # "a photo of a kitchen ..." vs "a photo of a sink ..."
    assert len(templates) >= 3
    # seeded per view: captioning one view alone gives the same words as in the full list
    assert make_captioner(WORLD, 7, str(data)).caption([items[40]]) == [a[40]]


def test_world_captions_real_world_metadata(tmp_path):
    """On a real generated house: every caption names the view's room and its top object."""
    from panogenpp.config import load_config
    from panogenpp.world.build import plan, scan_paths, write_scan

    cfg = load_config(ROOT / "configs" / "test.yaml")  # resolved: config.yaml + the test overlay
    entry = plan(cfg["seed"], cfg["world"])[0]
    write_scan(cfg["seed"], cfg["world"], entry, tmp_path / "data", progress=False)
    meta = json.loads(scan_paths(tmp_path / "data", entry["scan"])["metadata"].read_text())
    vps = sorted(meta["views"])[:2]
    views = make_views(tmp_path / "views", entry["scan"], vps, size=(8, 6))
    captioner = make_captioner(WORLD, cfg["seed"], str(tmp_path / "data"))
    items = list_views(views, entry["scan"])
    caps = captioner.caption(items)
    for it, cap in zip(items, caps):
        v = meta["views"][it.viewpoint][it.view]
        assert cap.startswith("a photo of ")
        room = "staircase" if view_room(v) == "stairs" else view_room(v)
        assert room in cap, (cap, v)
        objs = view_objects(v)
        if objs:
            top = {"shelves": "shelf", "stairs": "staircase"}.get(objs[0], objs[0])
            assert top in cap, (cap, v)
    assert len(set(caps)) > len(caps) // 3


def test_world_missing_metadata(tmp_path):
    views = make_views(tmp_path / "views", SCAN, ["vp1"])
    captioner = make_captioner(WORLD, 0, str(tmp_path / "nowhere"))
    with pytest.raises(PanogenError) as e:
        caption_scan(captioner, SCAN, views, tmp_path / "out" / f"{SCAN}.jsonl", 8, progress=False)
    assert str(tmp_path / "nowhere" / "v1" / "scans" / SCAN / "world_metadata.json") in str(e.value)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "out" / f"{SCAN}.jsonl").exists()


# ---------------------------------------------------------------- JSONL layout, export

def test_jsonl_layout_and_export(world_setup, tmp_path):
    views, data = world_setup
    out = tmp_path / "out" / f"{SCAN}.jsonl"
    captioner = Counting(make_captioner(WORLD, 7, str(data)))
    counts = caption_scan(captioner, SCAN, views, out, batch_size=8, progress=False)
    assert counts == {"scan": SCAN, "views": 72, "done_before": 0, "captioned": 72}
    assert not partial_path(out).exists()
    lines = out.read_text().splitlines()
    assert len(lines) == 72
    recs = [json.loads(x) for x in lines]
    assert all(list(r) == ["scan", "viewpoint", "view", "caption"] for r in recs)
    assert [(r["viewpoint"], r["view"]) for r in recs] == [(vp, ix) for vp in ("vpA", "vpB") for ix in range(36)]
    assert all(type(r["view"]) is int and r["scan"] == SCAN for r in recs)
    assert read_captions(out) == recs

    exp = tmp_path / "captions.json"
    export_captions_json([out], exp)
    panogen = json.loads(exp.read_text())
    assert len(panogen) == 72
    assert panogen[f"{SCAN}_vpA_0"] == [recs[0]["caption"]]
    assert panogen[f"{SCAN}_vpB_35"] == [recs[-1]["caption"]]
    assert all(isinstance(v, list) and len(v) == 1 for v in panogen.values())

    # a finished scan is not captioned again and its file is not rewritten
    before = (out.read_bytes(), out.stat().st_mtime_ns)
    again = Counting(make_captioner(WORLD, 7, str(data)))
    assert caption_scan(again, SCAN, views, out, 8, progress=False)["captioned"] == 0
    assert again.n == 0 and (out.read_bytes(), out.stat().st_mtime_ns) == before


def test_truncated_last_line_is_dropped_and_recaptioned(world_setup, tmp_path):
    views, data = world_setup
    ref = tmp_path / "ref" / f"{SCAN}.jsonl"
    caption_scan(make_captioner(WORLD, 7, str(data)), SCAN, views, ref, 8, progress=False)
    lines = ref.read_bytes().splitlines(keepends=True)

    out = tmp_path / "out" / f"{SCAN}.jsonl"
    out.parent.mkdir()
    partial_path(out).write_bytes(b"".join(lines[:10]) + lines[10][:17])  # killed mid-write
    captioner = Counting(make_captioner(WORLD, 7, str(data)))
    counts = caption_scan(captioner, SCAN, views, out, 8, progress=False)
    assert counts["done_before"] == 10 and counts["captioned"] == 62 and captioner.n == 62
    assert out.read_bytes() == ref.read_bytes()
    assert not partial_path(out).exists()


def test_a_partial_file_of_other_settings_is_not_resumed(world_setup, tmp_path):
    from panogenpp.captions import captioner_fingerprint

    views, data = world_setup
    refs = {}
    for seed in (7, 8):
        refs[seed] = tmp_path / f"ref{seed}" / f"{SCAN}.jsonl"
        caption_scan(make_captioner(WORLD, seed, str(data)), SCAN, views, refs[seed], 8, progress=False)
    assert refs[7].read_bytes() != refs[8].read_bytes()
    fp = {seed: captioner_fingerprint({**WORLD, "batch_size": 8}, seed, str(data), SCAN) for seed in (7, 8)}
    assert fp[7] == captioner_fingerprint({**WORLD, "batch_size": 32}, 7, str(data), SCAN)  # batch size: same run
    out = tmp_path / "out" / f"{SCAN}.jsonl"
    out.parent.mkdir()
    mark = partial_path(out).with_name(partial_path(out).name + ".fingerprint")
    for seed, done_before in ((7, 10), (8, 0)):  # the seed-7 run's partial file, resumed by seed 7 only
        partial_path(out).write_bytes(b"".join(refs[7].read_bytes().splitlines(keepends=True)[:10]))
        mark.write_text(fp[7])
        out.unlink(missing_ok=True)
        counts = caption_scan(make_captioner(WORLD, seed, str(data)), SCAN, views, out, 8,
                              progress=False, fingerprint=fp[seed])
        assert counts["done_before"] == done_before
        assert out.read_bytes() == refs[seed].read_bytes()
        assert not partial_path(out).exists() and not mark.exists()


def test_a_scans_fingerprint_reads_its_own_metadata_only(world_setup, tmp_path):
    """The world backend's fingerprint is the scan's world metadata: another scan's files, and the
    temp folder of another scan's world job renaming its skyboxes into place, leave it as it is (the
    README's run once failed on such a file vanishing mid-walk); rewriting this scan's metadata changes it."""
    import os

    from panogenpp.captions import captioner_fingerprint
    from panogenpp.io import run_fingerprint

    views, data = world_setup
    fp = captioner_fingerprint(WORLD, 7, str(data), SCAN)
    other = data / "v1" / "scans" / "otherScan"
    (other / ".matterport_skybox_images.ab12.tmp").mkdir(parents=True)
    (other / ".matterport_skybox_images.ab12.tmp" / "x_skybox0_sami.jpg").write_bytes(b"jpg")
    write_metadata(data, "otherScan", ["vpC"])
    assert captioner_fingerprint(WORLD, 7, str(data), SCAN) == fp
    assert captioner_fingerprint(WORLD, 7, str(data), "otherScan") != fp
    meta = data / "v1" / "scans" / SCAN / "world_metadata.json"
    os.utime(meta, ns=(meta.stat().st_atime_ns, meta.stat().st_mtime_ns + 10**9))
    assert captioner_fingerprint(WORLD, 7, str(data), SCAN) != fp
    # folders: writes in progress (dot names) are not inputs yet; committed files are
    folder = run_fingerprint({}, d=other)
    (other / ".world_metadata.json.x1.tmp").write_text("{}")
    assert run_fingerprint({}, d=other) == folder
    (other / "extra.json").write_text("{}")
    assert run_fingerprint({}, d=other) != folder


def test_a_finished_file_is_kept_only_by_the_run_that_wrote_it(world_setup, tmp_path):
    from panogenpp.captions import captioner_fingerprint

    views, data = world_setup
    fp = {seed: captioner_fingerprint(WORLD, seed, str(data), SCAN) for seed in (7, 8)}
    refs = {}
    for seed in (7, 8):
        refs[seed] = tmp_path / f"ref{seed}" / f"{SCAN}.jsonl"
        caption_scan(make_captioner(WORLD, seed, str(data)), SCAN, views, refs[seed], 8, progress=False)
    out = tmp_path / "out" / f"{SCAN}.jsonl"
    mark = out.with_name(out.name + ".fingerprint")

    def run(seed):
        return caption_scan(make_captioner(WORLD, seed, str(data)), SCAN, views, out, 8,
                            progress=False, fingerprint=fp[seed])

    assert run(7)["captioned"] == 72 and mark.read_text() == fp[7]
    assert run(7)["captioned"] == 0 and out.read_bytes() == refs[7].read_bytes()  # the same run: nothing to do
    assert run(8)["captioned"] == 72 and out.read_bytes() == refs[8].read_bytes()  # another seed: all again
    assert mark.read_text() == fp[8]
    mark.unlink()  # a file without its fingerprint (an older version, or copied in): captioned again
    assert run(8)["captioned"] == 72 and out.read_bytes() == refs[8].read_bytes()


@pytest.mark.parametrize("which", ["partial", "final"])
def test_corrupt_middle_line_is_an_error_and_file_kept(world_setup, tmp_path, which):
    views, data = world_setup
    ref = tmp_path / "ref" / f"{SCAN}.jsonl"
    caption_scan(make_captioner(WORLD, 7, str(data)), SCAN, views, ref, 8, progress=False)
    lines = ref.read_bytes().splitlines(keepends=True)
    out = tmp_path / "out" / f"{SCAN}.jsonl"
    out.parent.mkdir()
    target = partial_path(out) if which == "partial" else out
    body = b"".join(lines[:5]) + b'{"scan": "scanA", "viewp\n' + b"".join(lines[6:12])
    target.write_bytes(body)
    captioner = Counting(make_captioner(WORLD, 7, str(data)))
    with pytest.raises(PanogenError) as e:
        caption_scan(captioner, SCAN, views, out, 8, progress=False)
    msg = str(e.value)
    assert str(target) in msg and "line 6" in msg and "\n" not in msg
    assert target.read_bytes() == body and captioner.n == 0
    assert sorted(p.name for p in out.parent.iterdir()) == [target.name]
    if which == "final":
        with pytest.raises(PanogenError, match="line 6"):
            read_captions(out)


def test_a_blank_caption_is_one_line_naming_the_view(world_setup, tmp_path):
    """A finished file with one blank caption (of 72) stops its reader, naming the file, the line and the
    view; a captioner that returns a blank caption stops the job before it is written."""
    views, data = world_setup
    out = tmp_path / "caps" / f"{SCAN}.jsonl"
    caption_scan(make_captioner(WORLD, 7, str(data)), SCAN, views, out, 8, progress=False)
    lines = out.read_text().splitlines()
    record = json.loads(lines[40])
    lines[40] = json.dumps({**record, "caption": " \t"})
    out.write_text("\n".join(lines) + "\n")
    with pytest.raises(PanogenError) as e:
        read_captions(out)
    msg = str(e.value)
    assert msg.startswith(f"{out}: line 41: view {record['view']}"
                          f" of viewpoint {record['viewpoint']} has a blank caption")
    assert "snakemake --cores 2 -f" in msg and "\n" not in msg

    class Blank:
        def __init__(self, inner):
            self.inner = inner

        def caption(self, items):
            caps = self.inner.caption(items)
            return caps[:-1] + [""] if items[0].view >= 8 else caps  # the second batch's last view

    fresh = tmp_path / "fresh" / f"{SCAN}.jsonl"
    with pytest.raises(PanogenError, match=r"view 15 of viewpoint vpA of scan scanA is blank"):
        caption_scan(Blank(make_captioner(WORLD, 7, str(data))), SCAN, views, fresh, 8, progress=False)
    done, _ = parse(partial_path(fresh), allow_truncated_tail=True)
    assert len(done) == 8 and not fresh.exists()  # the first batch kept for the rerun, nothing blank written


# ---------------------------------------------------------------- bad images

def test_missing_and_corrupt_images(world_setup, tmp_path):
    views, data = world_setup
    out = tmp_path / "out" / f"{SCAN}.jsonl"
    captioner = make_captioner(WORLD, 7, str(data))
    missing = views / SCAN / "vpA" / "5.png"
    missing.unlink()
    with pytest.raises(PanogenError) as e:
        caption_scan(captioner, SCAN, views, out, 8, progress=False)
    # a plain rerun would not rewrite a file of a finished views folder: the line gives the command that does
    assert str(missing) in str(e.value) and f"snakemake --cores 2 -f {views / SCAN} " in str(e.value)

    Image.new("RGB", (4, 4)).save(missing)
    bad = views / SCAN / "vpB" / "7.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    with pytest.raises(PanogenError) as e:
        caption_scan(captioner, SCAN, views, out, 8, progress=False)
    assert str(bad) in str(e.value) and "corrupt" in str(e.value) and "\n" not in str(e.value)
    # the batches finished before the bad image are kept for the restart: 5 batches of 8 views
    # (vpA 0..35, vpB 0..3); the 6th batch holds vpB/7.png
    assert len(partial_path(out).read_text().splitlines()) == 40


def test_cli_bad_image_is_one_line(world_setup, tmp_path):
    views, data = world_setup
    bad = views / SCAN / "vpA" / "3.png"
    bad.write_bytes(b"garbage")
    r = subprocess.run([sys.executable, "-m", "panogenpp.captions", "--views", str(views), "--out",
                        str(tmp_path / "out"), "--data-dir", str(data), "--no-progress"],
                       capture_output=True, text=True, env=_env(), cwd=ROOT, timeout=120)
    assert r.returncode == 1
    err = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(err) == 1 and err[0].startswith("panogenpp: error: ") and str(bad) in err[0], r.stderr


def test_cli_help():
    r = subprocess.run([sys.executable, "-m", "panogenpp.captions", "--help"], capture_output=True, text=True,
                       env=_env(), cwd=ROOT, timeout=60)
    assert r.returncode == 0
    for opt in ("--views", "--scan", "--out", "--export", "--backend", "--model", "--batch-size", "--dtype",
                "--device", "--data-dir", "--seed"):
        assert opt in r.stdout


# ---------------------------------------------------------------- BLIP-2

def test_strip_prompt_echoing_and_not():
    assert strip_prompt("a photo of a kitchen with a sink", PROMPT) == "a kitchen with a sink"  # OPT echo
    assert strip_prompt("a kitchen with a sink", PROMPT) == "a kitchen with a sink"            # T5
    assert strip_prompt("  A Photo of   a  kitchen \n", PROMPT) == "a kitchen"
    assert strip_prompt("a photo of", PROMPT) == ""
    assert strip_prompt("a photographer's studio", "a photo") == "a photographer's studio"  # word boundary
    assert compose("a kitchen", PROMPT, True) == "a photo of a kitchen"
    assert compose("", PROMPT, True) == "a photo of"
    assert compose(strip_prompt("a photo of a bed", PROMPT), PROMPT, True) == "a photo of a bed"


def test_tiny_blip2_loads_like_the_real_checkpoint(tiny_t5):
    import torch
    from transformers import Blip2ForConditionalGeneration, Blip2Processor

    files = {p.name for p in tiny_t5.iterdir()}
    assert {"config.json", "model.safetensors", "tokenizer.json", "tokenizer_config.json",
            "processor_config.json", "generation_config.json"} <= files
    proc = Blip2Processor.from_pretrained(tiny_t5)
    model = Blip2ForConditionalGeneration.from_pretrained(tiny_t5, dtype=torch.float32)
    assert model.config.text_config.model_type == "t5" and not model.config.use_decoder_only_language_model
    assert proc.num_query_tokens == model.config.num_query_tokens == 4
    tok = proc.tokenizer
    assert tok.convert_tokens_to_ids("<image>") == model.config.image_token_index
    ids = tok("a photo of a kitchen with a sink").input_ids
    special = set(tok.all_special_ids)
    assert len([i for i in ids if i not in special]) == 8 and ids[-1] == tok.eos_token_id
    assert tok.decode(ids, skip_special_tokens=True) == "a photo of a kitchen with a sink"
    enc = proc(images=[Image.new("RGB", (40, 30))], text=[PROMPT], return_tensors="pt")
    assert enc["pixel_values"].shape == (1, 3, 32, 32)
    assert enc["input_ids"][0, :4].tolist() == [model.config.image_token_index] * 4


def test_blip2_captions_end_to_end(tiny_t5, tmp_path):
    views = make_views(tmp_path / "views", SCAN, ["vp1"])
    items = list_views(views, SCAN)[:12]
    caps4 = make_captioner(blip_cfg(tiny_t5, batch_size=4), 0, None).caption(items)
    caps1 = make_captioner(blip_cfg(tiny_t5, batch_size=1), 0, None).caption(items)
    # config.yaml: LAVIS's beam search, PanoGen's storage
    assert CAPTIONS["num_beams"] > 1 and not CAPTIONS["prepend_prompt"]
    assert caps1 == caps4  # deterministic decoding: a view's caption does not depend on its batch
    assert all(isinstance(c, str) and c and not c.startswith("a photo of") for c in caps4)
    assert len(set(caps4)) >= 2  # the words depend on the image
    prefixed = make_captioner(blip_cfg(tiny_t5, prepend_prompt=True), 0, None).caption(items)
    assert prefixed == [f"{PROMPT} {c}" for c in caps4]
    greedy = make_captioner(blip_cfg(tiny_t5, num_beams=1), 0, None)
    assert greedy._generation_config.num_beams == 1 and not greedy._generation_config.do_sample
    assert make_captioner(blip_cfg(tiny_t5), 0, None)._generation_config.num_beams == CAPTIONS["num_beams"]
    assert greedy.caption(items) != caps4  # beam search finds other words than greedy decoding on some views
    bf16 = make_captioner(blip_cfg(tiny_t5, dtype="bfloat16"), 0, None).caption(items[:2])
    assert all(isinstance(c, str) for c in bf16)

    out = tmp_path / "out" / f"{SCAN}.jsonl"
    counts = caption_scan(make_captioner(blip_cfg(tiny_t5), 0, None), SCAN, views, out, 4, progress=False)
    assert counts["captioned"] == 36
    assert [r["caption"] for r in read_captions(out)][:12] == caps4


def test_blip2_decoder_only_echo_is_stripped(tmp_path):
    """BLIP-2 OPT returns prompt + continuation; the stored caption has the prompt once."""
    model = build_tiny_blip2(tmp_path / "blip2-tiny-opt", seed=0, text_model="opt")
    views = make_views(tmp_path / "views", SCAN, ["vp1"])
    items = list_views(views, SCAN)[:4]
    captioner = make_captioner(blip_cfg(model, prepend_prompt=True), 0, None)
    assert captioner.model.config.use_decoder_only_language_model
    caps = captioner.caption(items)
    assert all(c.startswith("a photo of ") and not c.startswith("a photo of a photo of") for c in caps)
    raw = captioner.processor.batch_decode(
        captioner.model.generate(**captioner.processor(images=[Image.open(items[0].image_path).convert("RGB")],
                                                       text=[PROMPT], return_tensors="pt"),
                                 generation_config=captioner._generation_config), skip_special_tokens=True)[0]
    assert raw.startswith(PROMPT)  # the decoder really echoes the prompt
    assert caps[0] == compose(strip_prompt(raw, PROMPT), PROMPT, True)


def test_blip2_bad_config(tiny_t5):
    with pytest.raises(PanogenError, match="captions.dtype"):
        make_captioner(blip_cfg(tiny_t5, dtype="float8"), 0, None)
    with pytest.raises(PanogenError, match=r"^captions.num_beams: 0 must be at least 1$"):
        make_captioner(blip_cfg(tiny_t5, num_beams=0), 0, None)
    with pytest.raises(PanogenError,
                       match=r"^captions.min_new_tokens: 9 must lie in 0 .. captions.max_new_tokens \(8\)$"):
        make_captioner(blip_cfg(tiny_t5, min_new_tokens=9), 0, None)
    with pytest.raises(PanogenError, match="captions.backend"):
        make_captioner({**CAPTIONS, "backend": "llava"}, 0, None)
    with pytest.raises(PanogenError, match="cannot load BLIP-2"):
        make_captioner(blip_cfg(tiny_t5.parent / "no-such-model"), 0, None)


# ---------------------------------------------------------------- resume after SIGKILL

@pytest.mark.workflow  # a captioning run killed and resumed: the slow tier
def test_resume_after_kill_equals_uninterrupted_run(tiny_t5, tmp_path, capsys):
    from panogenpp.captions.__main__ import main

    vps = [f"vp{i}" for i in range(4)]
    views = make_views(tmp_path / "views", SCAN, vps)
    args = ["--views", str(views), "--backend", "blip2", "--model", str(tiny_t5), "--batch-size", "1",
            "--max-new-tokens", "16", "--no-progress"]

    ref = tmp_path / "ref" / f"{SCAN}.jsonl"
    caption_scan(make_captioner(blip_cfg(tiny_t5, batch_size=1, max_new_tokens=16), 0, None),
                 SCAN, views, ref, 1, progress=False)

    out_dir = tmp_path / "out"
    part = partial_path(out_dir / f"{SCAN}.jsonl")
    proc = subprocess.Popen([sys.executable, "-m", "panogenpp.captions", *args, "--out", str(out_dir)],
                            env=_env(), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 90
    while time.time() < deadline and proc.poll() is None:
        if part.exists() and part.read_bytes().count(b"\n") >= 10:
            break
        time.sleep(0.005)
    assert proc.poll() is None, "the captioning run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stdout.close()
    proc.stderr.close()
    assert not (out_dir / f"{SCAN}.jsonl").exists()
    kept = part.read_bytes().count(b"\n")
    assert 10 <= kept < 144
    assert part.read_bytes()[: part.read_bytes().rfind(b"\n") + 1] == b"".join(ref.read_bytes().splitlines(True)[:kept])

    capsys.readouterr()
    main([*args, "--out", str(out_dir), "--export", str(tmp_path / "captions.json")])
    counts = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert counts == {"scan": SCAN, "views": 144, "done_before": kept, "captioned": 144 - kept}
    assert (out_dir / f"{SCAN}.jsonl").read_bytes() == ref.read_bytes()
    assert not part.exists()
    assert len(json.loads((tmp_path / "captions.json").read_text())) == 144


def test_a_finished_caption_file_without_lines_is_one_line(tmp_path):
    out = tmp_path / f"{SCAN}.jsonl"
    out.write_text("")
    with pytest.raises(PanogenError) as e:
        read_captions(out)
    message = str(e.value)
    assert message.startswith(f"{out}: no captions (an empty file); caption the scan again") and "\n" not in message

"""The controls (panogenpp/controls.py): restyled keeps the world's geometry and changes its look,
shuffled gives each covered viewpoint another's views, both deterministic; the workflow plans them
only where a config makes them rows."""
import json

import numpy as np
import pytest
from PIL import Image

from conftest import job_counts
from panogenpp.config import load_config
from panogenpp.controls import commit_scans, restyle_scan, shuffle_scan, shuffle_sources
from panogenpp.errors import PanogenError
from panogenpp.generation import select_viewpoints
from panogenpp.mp3d import load_connectivity
from panogenpp.views import read_views, slice_scan
from panogenpp.world import plan
from panogenpp.world.build import house_of, restyled_house
from panogenpp.world.render import Renderer

PIXEL_BOUND = 4.0  # mean absolute difference (of 255) a restyled view is at least from its original
COVERED = 2  # viewpoints of the training scan in a control set: seconds of rendering at the test world's 64 px faces


@pytest.fixture(scope="module")
def scene(world_dir, test_config, tmp_path_factory):
    """The tiny world's training scan: its entry, connectivity, original views and covered viewpoints."""
    cfg = test_config
    entry = next(e for e in plan(cfg["seed"], cfg["world"]) if e["split"] == "train")
    scan = entry["scan"]
    graph = load_connectivity(world_dir / "connectivity" / f"{scan}_connectivity.json")
    views = tmp_path_factory.mktemp("controls") / "views"
    v = cfg["views"]
    slice_scan(graph, world_dir / "v1" / "scans" / scan / "matterport_skybox_images", views / scan, v["source"],
               v["width"], v["height"], v["vfov"], v["format"], progress=False)
    covered = select_viewpoints([g.image_id for g in graph if g.included], COVERED, cfg["seed"], scan)
    return entry, graph, views, covered


def _restyled(scene, cfg, out):
    entry, graph, _, covered = scene
    n = restyle_scan("restyled", cfg["seed"], cfg["world"], entry, graph, covered, cfg["views"], out, progress=False)
    commit_scans([out])
    return n


@pytest.fixture(scope="module")
def restyled(scene, test_config, tmp_path_factory):
    out = tmp_path_factory.mktemp("restyled") / scene[0]["scan"]
    assert _restyled(scene, test_config, out) == COVERED
    return out


def test_restyled_keeps_the_house_and_changes_its_style(scene, test_config):
    """Rooms, furniture boxes, classes and viewpoint poses are the original house's; the style is
    another draw (the world's per-pixel class and instance render is the same in both)."""
    entry, *_ = scene
    w = test_config["world"]
    original = house_of(test_config["seed"], w, entry)
    new = restyled_house(test_config["seed"], w, entry)
    for name in ("lo", "hi", "mat", "cls", "box_room", "box_obj", "unobstructed", "visible"):
        assert np.array_equal(getattr(original, name), getattr(new, name)), name
    assert [(v.image_id, v.position.tolist(), v.rotation.tolist()) for v in original.viewpoints] == \
        [(v.image_id, v.position.tolist(), v.rotation.tolist()) for v in new.viewpoints]
    assert new.style.family in w["families"]["train"]
    assert not np.allclose(original.style.colors, new.style.colors)
    a, b = Renderer(original), Renderer(new)
    for ix_heading in (0.0, 2.0):
        _, cls_a, room_a, box_a = a.perspective(0, ix_heading, 0.0, 32, 24, np.radians(60), shade=False, boxes=True)
        _, cls_b, room_b, box_b = b.perspective(0, ix_heading, 0.0, 32, 24, np.radians(60), shade=False, boxes=True)
        assert np.array_equal(cls_a, cls_b) and np.array_equal(room_a, room_b) and np.array_equal(box_a, box_b)


def test_restyled_views_are_the_originals_geometry_in_other_pixels(scene, restyled, test_config):
    """The covered viewpoints only, each 36 views of the originals' size, recorded with the new style;
    every view lies farther from its original (mean absolute difference, of 255) than
    re-encoding it as JPEG at the world's quality does, the smallest change that is not a new look, and
    a panorama's views lie more than PIXEL_BOUND from the originals on average. The same style through
    the same path differs by 0 (the next test); a new palette and lighting of the same family moves a
    view by 3.1 to 20 levels on this scan (measured: a view of the ceiling alone moves least)."""
    entry, graph, views, covered = scene
    assert sorted(p.name for p in restyled.iterdir()) == sorted(covered)
    for vp in covered:
        new, old = read_views(restyled, vp, "png"), read_views(views / entry["scan"], vp, "png")
        assert new.shape == old.shape == (36, test_config["views"]["height"], test_config["views"]["width"], 3)
        diff = np.abs(new.astype(int) - old.astype(int)).reshape(36, -1).mean(axis=1)
        jpeg = np.array([_jpeg_cost(o, test_config["world"]["skybox"]["jpeg_quality"]) for o in old])
        assert (diff > jpeg).all(), (diff / jpeg).min()
        assert diff.mean() > PIXEL_BOUND, diff.mean()
        record = json.loads((restyled / vp / "generation.json").read_text())
        assert (record["setting"], record["scan"], record["viewpoint"]) == ("restyle", entry["scan"], vp)
        assert record["style"] == restyled_house(test_config["seed"], test_config["world"], entry).style.to_json()


def _jpeg_cost(img, quality):
    import io

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG", quality=quality)
    return np.abs(np.asarray(Image.open(buf)).astype(int) - img.astype(int)).mean()


def test_restyled_in_the_original_style_is_the_original(scene, test_config, tmp_path, monkeypatch):
    """The restyled path with the house's own style gives the originals' views exactly: only the
    style differs between the two sets, not the rendering, the JPEG round trip or the slicing."""
    import panogenpp.world.build as build

    entry, graph, views, covered = scene
    w = test_config["world"]
    own = house_of(test_config["seed"], w, entry)
    monkeypatch.setattr(build, "restyled_house", lambda seed, wcfg, e: own)
    _restyled(scene, test_config, tmp_path / entry["scan"])
    for vp in covered:
        again = read_views(tmp_path / entry["scan"], vp, "png")
        assert np.array_equal(again, read_views(views / entry["scan"], vp, "png"))


def test_restyled_is_the_same_bytes_twice(scene, restyled, test_config, tmp_path):
    _restyled(scene, test_config, tmp_path / scene[0]["scan"])
    files = sorted(p.relative_to(restyled) for p in restyled.rglob("*") if p.is_file())
    assert files and files == sorted(p.relative_to(tmp_path / scene[0]["scan"])
                                     for p in (tmp_path / scene[0]["scan"]).rglob("*") if p.is_file())
    for f in files:
        assert (restyled / f).read_bytes() == (tmp_path / scene[0]["scan"] / f).read_bytes(), f


def test_restyle_without_the_world_is_one_line(scene, test_config, tmp_path):
    entry, graph, _, covered = scene
    with pytest.raises(PanogenError, match=r"^generate.extra_sets.restyled: a restyle control renders the "
                                           r"procedural world again, and world is null \(real data\)"):
        restyle_scan("restyled", 0, None, None, graph, covered, test_config["views"], tmp_path / "x")


def test_shuffle_is_a_seeded_derangement_across_scans():
    covered = {"a": ["1", "2", "3"], "b": ["4"], "c": ["5", "6", "7", "8"]}
    keys = [(s, v) for s in covered for v in covered[s]]
    cross = 0
    for seed in range(50):
        src = shuffle_sources(seed, covered)
        assert sorted(src) == sorted(keys) and sorted(src.values()) == sorted(keys)  # a permutation
        assert all(src[k] != k for k in keys)  # never its own
        cross += sum(src[k][0] != k[0] for k in keys)
        assert shuffle_sources(seed, covered) == src
    assert cross > 0  # a viewpoint may get another scan's
    assert shuffle_sources(0, {"a": ["1", "2"]}) == {("a", "1"): ("a", "2"), ("a", "2"): ("a", "1")}
    with pytest.raises(PanogenError, match=r"^shuffle control: 1 covered viewpoint\(s\)"):
        shuffle_sources(0, {"a": ["1"]})


def test_shuffled_views_are_another_viewpoints_originals_byte_for_byte(scene, tmp_path):
    entry, graph, views, _ = scene
    scan = entry["scan"]
    covered = {scan: sorted(g.image_id for g in graph if g.included)}  # every viewpoint: a longer derangement
    sources = shuffle_sources(3, covered)
    outs = []
    for run in ("one", "two"):
        out = tmp_path / run / scan
        assert shuffle_scan("shuffled", 3, scan, sources, views, "png", out) == len(covered[scan])
        commit_scans([out])
        outs.append(out)
    for vp in covered[scan]:
        src_scan, src_vp = sources[(scan, vp)]
        assert src_vp != vp
        for ix in range(36):
            got = (outs[0] / vp / f"{ix}.png").read_bytes()
            assert got == (views / src_scan / src_vp / f"{ix}.png").read_bytes()
            assert got == (outs[1] / vp / f"{ix}.png").read_bytes()  # deterministic
        assert json.loads((outs[0] / vp / "generation.json").read_text())["source"] == \
            {"scan": src_scan, "viewpoint": src_vp}


def test_shuffled_jpg_views_keep_their_pixels(scene, tmp_path):
    entry, graph, views, _ = scene
    scan = entry["scan"]
    vps = sorted(g.image_id for g in graph if g.included)[:2]
    for vp in vps:  # the two viewpoints' views as jpg, as real R2R views are
        (tmp_path / "jpg" / scan / vp).mkdir(parents=True)
        for ix in range(36):
            Image.open(views / scan / vp / f"{ix}.png").save(tmp_path / "jpg" / scan / vp / f"{ix}.jpg", quality=95)
    out = tmp_path / "out" / scan
    shuffle_scan("shuffled", 0, scan, shuffle_sources(0, {scan: vps}), tmp_path / "jpg", "jpg", out)
    commit_scans([out])
    assert np.array_equal(read_views(out, vps[0], "png"), read_views(tmp_path / "jpg" / scan, vps[1], "jpg"))


@pytest.mark.workflow  # runs snakemake -n: the slow tier
def test_the_study_plans_the_controls_and_the_default_does_not(test_config):
    """configs/study.yaml makes them rows of Tables 1 and 6 (one controls job per set); the default's main
    command plans no control; a control's folder is the controls rule's, never generate's."""
    assert job_counts("study", "--configfile", "configs/study.yaml", "--quiet", "rules")["controls"] == 2
    assert "controls" not in job_counts("--quiet", "rules")
    scan = next(e["scan"] for e in plan(0, load_config()["world"]) if e["split"] == "train")  # config.yaml's
    planned = job_counts(f"work/generated/shuffled/{scan}", "--quiet", "rules")
    assert planned["controls"] == 1 and "generate" not in planned

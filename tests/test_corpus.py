"""The generic pre-training corpus (panogenpp.diffusion.corpus): room finishes and its options-aware cache."""

from __future__ import annotations

import numpy as np

from tools import corpus as C

TINY = dict(seed=5, split="pretrain", n_images=6, families=("vivid", "dark"), views_per_house=3, width=32,
            height=24, supersample=1, progress=False)


def test_room_finishes_change_the_surfaces_not_the_houses_or_views():
    plain = C.render_corpus(**TINY)
    finished = C.render_corpus(**TINY, room_finishes=True)
    assert plain["images"].shape == finished["images"].shape == (6, 24, 32, 3)
    # the same houses and families: the finishes draw no layout randomness
    assert list(plain["scans"]) == list(finished["scans"]) and list(plain["families"]) == list(finished["families"])
    assert not np.array_equal(plain["images"], finished["images"])
    assert np.array_equal(C.render_corpus(**TINY, room_finishes=True)["images"], finished["images"])


def test_the_cache_is_reused_only_for_the_options_it_was_rendered_with(tmp_path, capsys):
    path = tmp_path / "generic.npz"
    opts = {k: v for k, v in TINY.items() if k != "progress"}
    first = C.load_or_render(path, progress=False, **opts)
    stamp = path.stat().st_mtime_ns
    again = C.load_or_render(path, progress=False, **opts)
    assert path.stat().st_mtime_ns == stamp  # read back, not re-rendered
    assert np.array_equal(first["images"], again["images"])

    finished = C.load_or_render(path, progress=False, **opts, room_finishes=True)
    assert "rendered with other options" in capsys.readouterr().err
    assert not np.array_equal(first["images"], finished["images"])
    # the cache now holds the finished corpus under its own options
    assert np.array_equal(C.load_corpus(path)["images"], finished["images"])
    assert path.stat().st_mtime_ns != stamp


def test_a_cache_of_an_older_house_drawing_is_rendered_again(tmp_path, capsys, monkeypatch):
    """Houses drawn by an earlier LAYOUT_VERSION are other houses for the same seeds: the cache is stale."""
    path = tmp_path / "generic.npz"
    opts = {k: v for k, v in TINY.items() if k != "progress"}
    monkeypatch.setattr(C, "LAYOUT_VERSION", C.LAYOUT_VERSION - 1)
    C.load_or_render(path, progress=False, **opts)
    stamp = path.stat().st_mtime_ns
    monkeypatch.undo()
    C.load_or_render(path, progress=False, **opts)
    assert "rendered with other options" in capsys.readouterr().err and path.stat().st_mtime_ns != stamp


def test_a_truncated_cache_is_rendered_again(tmp_path, capsys):
    path = tmp_path / "generic.npz"
    opts = {k: v for k, v in TINY.items() if k != "progress"}
    first = C.load_or_render(path, progress=False, **opts)
    path.write_bytes(path.read_bytes()[:200])  # an interrupted copy
    again = C.load_or_render(path, progress=False, **opts)
    assert "unreadable" in capsys.readouterr().err
    assert np.array_equal(first["images"], again["images"])
    assert np.array_equal(C.load_corpus(path)["images"], first["images"])


def test_corpus_from_config_passes_each_parts_room_finishes(tmp_path):
    cc = {"cache_dir": str(tmp_path), "workers": 1, "width": 32, "height": 24, "vfov_deg": 60,
          "max_elev_deg": 35, "supersample": 1,
          "generic": {"seed": 5, "split": "pretrain", "n_images": 6, "views_per_house": 3,
                      "families": ["vivid", "dark"], "room_finishes": True}}
    got = C.corpus_from_config(cc, "generic", progress=False)
    want = C.render_corpus(**TINY, room_finishes=True)
    assert np.array_equal(got["images"], want["images"])
    assert list(got["captions"]) == list(want["captions"])

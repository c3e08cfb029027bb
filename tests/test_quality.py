"""FID, KID, CLIP-score, seam score and the Table 6 writer."""
import math

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from panogenpp.errors import PanogenError
from panogenpp.quality import (clip_score, fid_bootstrap_std, fid_table, frechet_distance, kid, mmd2_unbiased,
                               seam_score)


def test_frechet_distance_of_a_set_with_itself_is_zero():
    x = np.random.default_rng(0).normal(size=(500, 6))
    assert frechet_distance(x, x) == pytest.approx(0, abs=1e-8)


def test_frechet_distance_matches_the_closed_form_for_gaussians():
    # N(0, I) vs N(m, s^2 I) in d dims: |m|^2 + d (1 - s)^2
    g = np.random.default_rng(1)
    d, n = 4, 200000
    a = g.normal(size=(n, d))
    b = g.normal(size=(n, d)) * 2.0 + 3.0
    assert frechet_distance(a, b) == pytest.approx(d * 9 + d * (1 - 2) ** 2, rel=0.02)


def test_fid_bootstrap_std_matches_the_spread_of_independent_draws():
    # panoramas of 36 views that share a per-panorama offset, as generated views do
    g = np.random.default_rng(2)
    d, P, V = 3, 30, 36
    real = g.normal(size=(20000, d))

    def draw():
        return (g.normal(size=(P, V, d)) * 0.9 + g.normal(size=(P, 1, d)) * 0.5 + 0.3).reshape(-1, d)

    spread = np.std([frechet_distance(draw(), real) for _ in range(300)], ddof=1)
    panos = [(f"scan{k % 3}", f"vp{k}") for k in range(P) for _ in range(V)]
    boot = np.mean([fid_bootstrap_std(draw(), panos, real, 50, s, "set") for s in range(6)])
    assert 0.7 * spread < boot < 1.4 * spread
    # resampling single views instead of whole panoramas would hide most of the spread
    x = draw()
    per_view = fid_bootstrap_std(x, [(0, i) for i in range(P * V)], real, 50, 0, "set")
    assert per_view < 0.6 * fid_bootstrap_std(x, panos, real, 50, 0, "set")
    # seeded; undefined with fewer than two resamples or a single panorama
    assert fid_bootstrap_std(x, panos, real, 10, 3, "set") == fid_bootstrap_std(x, panos, real, 10, 3, "set")
    assert np.isnan(fid_bootstrap_std(x, panos, real, 1, 0, "set"))
    assert np.isnan(fid_bootstrap_std(x, [("s", "vp")] * len(x), real, 10, 0, "set"))


def test_wrong_shaped_features_are_one_clear_error():
    with pytest.raises(PanogenError, match="same D"):
        frechet_distance(np.zeros((10, 3)), np.zeros((10, 4)))
    with pytest.raises(PanogenError, match="KID"):
        kid(np.zeros((10, 3)), np.zeros(10))
    with pytest.raises(PanogenError, match="pair up"):
        clip_score(np.ones((3, 4)), np.ones((2, 4)))


def test_unbiased_mmd_matches_the_definition_by_loops():
    g = np.random.default_rng(2)
    x, y = g.normal(size=(5, 3)), g.normal(size=(4, 3)) + 0.5

    def k(a, b):
        return (a @ b / 3 + 1) ** 3

    xx = sum(k(x[i], x[j]) for i in range(5) for j in range(5) if i != j) / 20
    yy = sum(k(y[i], y[j]) for i in range(4) for j in range(4) if i != j) / 12
    xy = sum(k(x[i], y[j]) for i in range(5) for j in range(4)) / 20
    assert mmd2_unbiased(x, y) == pytest.approx(xx + yy - 2 * xy, rel=1e-12)


def test_kid_is_near_zero_for_one_distribution_and_positive_for_a_shift():
    g = np.random.default_rng(3)
    a, b = g.normal(size=(2000, 8)), g.normal(size=(2000, 8))
    same, same_std = kid(a, b, subsets=20, subset_size=500, seed=0)
    shifted, _ = kid(a, b + 1.0, subsets=20, subset_size=500, seed=0)
    assert abs(same) < 3 * same_std + 1e-3  # unbiased: centred on 0, can be slightly negative
    assert shifted > 0.5 and shifted > 50 * abs(same)
    assert kid(a, b, subsets=20, subset_size=500, seed=0) == (same, same_std)  # seeded


def test_clip_score_is_100_times_the_clipped_cosine():
    img = np.array([[1.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    txt = np.array([[1.0, 1.0], [-1.0, 0.0], [3.0, 0.0]])  # cos = 0.7071, -1 (clipped to 0), 1
    assert clip_score(img, txt) == pytest.approx(100 * (math.sqrt(0.5) + 0 + 1) / 3)


def _analytic_panorama(width=64, height=48, vfov_deg=60.0):
    """36 views of a smooth colour field of the viewing direction: consistent by construction."""
    from panogenpp import geometry

    views = []
    for ix in range(36):
        h, e = geometry.view_angles(ix)
        d = geometry.perspective_rays(float(h), float(e), width, height, math.radians(vfov_deg))
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        views.append(np.round(127.5 + 100 * d).astype(np.uint8))
    return np.stack(views)


def test_seam_score_is_low_for_a_seamless_panorama_and_rises_with_a_discontinuity():
    views = _analytic_panorama()
    seamless = seam_score(views, 60.0)
    assert seamless < 1.0  # resampling and rounding error only
    broken = views.copy()
    broken[23] += 20  # the last horizon view, off by 20 levels: pairs 22->23 and 23->12 disagree by 20
    assert seam_score(broken, 60.0) == pytest.approx(seamless + 2 * 20 / 36, abs=0.1)
    with pytest.raises(PanogenError, match="36 views"):
        seam_score(views[:12], 60.0)


def _write(folder, vp, views):
    (folder / vp).mkdir(parents=True, exist_ok=True)
    for ix, im in enumerate(views):
        Image.fromarray(im).save(folder / vp / f"{ix}.png")


def test_fid_table_has_table6_layout_and_names_its_extractor(tmp_path):
    from test_features import clip_encoder, save_tiny_clip


    enc = clip_encoder(save_tiny_clip(tmp_path / "clip"))
    g = np.random.default_rng(4)
    real = {vp: _analytic_panorama() for vp in ("vp1", "vp2")}
    for vp, v in real.items():
        _write(tmp_path / "views" / "scanA", vp, v)
        _write(tmp_path / "gen" / "same" / "scanA", vp, v)  # a "generated" set identical to the real views
    noisy = g.integers(0, 255, (36, 48, 64, 3)).astype(np.uint8)
    for vp in ("vp1", "vp2"):
        _write(tmp_path / "gen" / "noise" / "scanA", vp, noisy)
    captions = {("scanA", vp, ix): "a photo of a kitchen" for vp in ("vp1", "vp2") for ix in range(36)}
    qcfg = {"n_views": None, "extractor": "auto", "inception_weights": None, "kid_subsets": 5,
            "kid_subset_size": 30, "fid_bootstrap": 4, "difference_resamples": 50, "difference_level": 0.95,
            "room_probe": {"l2": 1e-3, "steps": 50}}
    vcfg = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    gen = {name: {"scanA": tmp_path / "gen" / name / "scanA"} for name in ("same", "noise")}
    df = fid_table({"scanA": tmp_path / "views" / "scanA"}, gen, captions, enc, qcfg, vcfg, 0, tmp_path / "t.csv",
                   "cpu", {"same": "Copy", "noise": "noise"}, tmp_path / "d.csv", None)
    back = pd.read_csv(tmp_path / "t.csv")
    assert list(back.columns) == ["method", "set", "FID", "FID_std", "KID", "KID_std", "colour FD", "CLIP-score",
                                  "seam score", "extractor", "n_views", "n_real", "n_panoramas", "room_acc",
                                  "room_acc_original", "room_views", "room_probe"]
    # no world metadata (real scans): the room columns empty and the note says why
    assert back["room_acc"].isna().all() and (back["room_views"] == 0).all()
    assert back["room_probe"].str.contains("no world metadata").all()
    assert list(back["method"]) == ["Copy", "noise", "Original views (reference)"]
    assert back["extractor"].str.startswith("clip:").all() and back["extractor"].nunique() == 1
    assert list(back["n_views"]) == [72, 72, 72] and (back["n_real"] == 72).all()
    same, noise, ref = df.iloc[0], df.iloc[1], df.iloc[2]
    assert same["FID"] == pytest.approx(0, abs=1e-6) and noise["FID"] > 1e-3
    # two identical panoramas: every resample is the real set itself
    assert same["FID_std"] == pytest.approx(0, abs=1e-6) and np.isnan(ref["FID_std"])
    # the later set against the earlier one, on the same panoramas: noise minus copy, all above 0
    d = pd.read_csv(tmp_path / "d.csv").iloc[0]
    assert (d["set"], d["reference_set"], d["panoramas"]) == ("noise", "same", 2)
    assert (d["difference"] == pytest.approx(noise["FID"] - same["FID"], rel=1e-5)
            and 0 < d["low"] <= d["difference"] <= d["high"])
    # colour FD: the thumbnails' Frechet distance, by hand for the noise set
    from panogenpp.quality import thumbnail_features

    assert same["colour FD"] == pytest.approx(0, abs=1e-5) and np.isnan(ref["colour FD"])
    real_thumbs = thumbnail_features(np.concatenate([real["vp1"], real["vp2"]]))
    assert noise["colour FD"] == pytest.approx(frechet_distance(thumbnail_features(np.concatenate([noisy, noisy])),
                                                                real_thumbs), rel=1e-9)
    assert noise["seam score"] > 10 * same["seam score"]
    assert same["CLIP-score"] == pytest.approx(ref["CLIP-score"]) and np.isnan(ref["FID"])

    # bad input: a missing view and an unconfigured Inception extractor are one line each
    (tmp_path / "gen" / "noise" / "scanA" / "vp1" / "3.png").unlink()
    with pytest.raises(PanogenError, match=r"vp1/3.png: missing"):
        fid_table({"scanA": tmp_path / "views" / "scanA"}, gen, captions, enc, qcfg, vcfg, 0, tmp_path / "u.csv",
                  "cpu", {"same": "Copy", "noise": "noise"}, tmp_path / "u_d.csv", None)
    with pytest.raises(PanogenError, match="quality.inception_weights"):
        fid_table({}, {}, captions, enc, {**qcfg, "extractor": "inception"}, vcfg, 0, tmp_path / "u.csv", "cpu", {},
                  tmp_path / "u_d.csv", None)
    for kind in ("inception", "auto"):  # auto with a mistyped path: an error, not the encoder's FID in its place
        with pytest.raises(PanogenError, match="quality.inception_weights: .*not found"):
            fid_table({}, {}, captions, enc, {**qcfg, "extractor": kind, "inception_weights": "no.pth"}, vcfg, 0,
                      tmp_path / "u.csv", "cpu", {}, tmp_path / "u_d.csv", None)
    assert not (tmp_path / "u.csv").exists()


def test_fid_difference_pairs_the_panoramas_and_refuses_other_ones():
    from panogenpp.quality import fid_difference

    g = np.random.default_rng(7)
    real = g.normal(size=(400, 4))
    panos = [(f"s", f"v{k // 20}") for k in range(200)]  # 10 panoramas of 20 views
    near = {"set": "near", "_feats": g.normal(size=(200, 4)), "_panoramas": panos}
    far = {"set": "far", "_feats": g.normal(size=(200, 4)) + 1.5, "_panoramas": panos}
    d = fid_difference(near, far, real, 200, 0.95, np.random.default_rng(0))
    assert d["difference"] == pytest.approx(frechet_distance(near["_feats"], real)
                                            - frechet_distance(far["_feats"], real))
    assert d["difference"] < 0 and d["high"] < 0 and d["excludes_zero"] and d["panoramas"] == 10
    same = fid_difference(near, near, real, 50, 0.95, np.random.default_rng(0))
    assert (same["difference"], same["low"], same["high"]) == (0.0, 0.0, 0.0)
    other = {**far, "_panoramas": [("s", f"w{k // 20}") for k in range(200)]}
    with pytest.raises(PanogenError, match=r"sets near and far hold other panoramas .* s_v0"):
        fid_difference(near, other, real, 50, 0.95, np.random.default_rng(0))


def test_view_distance_pairs_views_by_position_and_scales_by_the_real_views():
    from panogenpp.quality import view_distance

    keys = [("s", "v", ix) for ix in range(3)]
    real = {"_feats": np.zeros((3, 2)), "_views": keys}
    b = {"_feats": np.array([[3.0, 4.0], [0.0, 5.0], [5.0, 0.0]]), "_views": keys}  # each 5 from the real view
    # a in another order, with a view b lacks: only the shared positions count, matched by key
    a = {"_feats": np.array([[9.0, 9.0], [5.0, 1.0], [3.0, 5.0]]), "_views": [("s", "v", 9), keys[2], keys[0]]}
    d = view_distance(a, b, real)
    assert d["views_compared"] == 2
    assert d["view_distance"] == pytest.approx((1.0 + 1.0) / 2)  # |(3,5)-(3,4)| and |(5,1)-(5,0)|
    assert d["real_view_distance"] == pytest.approx(5.0)
    assert np.isnan(view_distance({"_feats": np.zeros((1, 2)), "_views": [("x", "y", 0)]}, b, real)["view_distance"])


def _room_sets(houses=("A", "B", "C"), per_room=6):
    """Three houses, two rooms, features that separate the rooms perfectly: dim 0 is +1 in a kitchen
    and -1 in a bedroom, dim 1 noise."""
    g = np.random.default_rng(7)
    keys, emb, rooms = [], [], {}
    for h in houses:
        for vp, room in (("k", "kitchen"), ("b", "bedroom")):
            for ix in range(per_room):
                keys.append((h, vp, ix))
                rooms[(h, vp, ix)] = room
                emb.append([1.0 if room == "kitchen" else -1.0, g.normal()])
    return keys, np.array(emb), rooms


def test_room_probe_reads_the_room_of_every_view_and_none_of_a_swapped_set():
    from panogenpp.quality import room_probe

    keys, emb, rooms = _room_sets()
    real = {"_emb": emb, "_views": keys}
    same = {"set": "same", "_emb": emb.copy(), "_views": keys}
    swapped = {"set": "swapped", "_emb": emb * [[-1, 1]], "_views": keys}  # every view another room's
    half = [i for i, k in enumerate(keys) if k[0] == "A"]  # a set on house A's viewpoints only
    part = {"set": "part", "_emb": emb[half], "_views": [keys[i] for i in half]}
    out, note = room_probe(real, [same, swapped, part], rooms, 1e-3, 200)
    assert out["original"] == {"room_acc": 1.0, "room_acc_original": 1.0, "room_views": 36}
    assert out["same"] == {"room_acc": 1.0, "room_acc_original": 1.0, "room_views": 36}
    assert out["swapped"]["room_acc"] == 0.0 and out["swapped"]["room_acc_original"] == 1.0
    assert out["part"] == {"room_acc": 1.0, "room_acc_original": 1.0, "room_views": 12}
    assert "3 houses" in note
    # one house: no other house to train on, so no number rather than a probe scored on its own views
    one = [i for i, k in enumerate(keys) if k[0] == "A"]
    out, note = room_probe({"_emb": emb[one], "_views": [keys[i] for i in one]}, [part], rooms, 1e-3, 200)
    assert np.isnan(out["part"]["room_acc"]) and np.isnan(out["original"]["room_acc"]) and "1 house" in note


def test_room_probe_never_trains_on_the_house_it_scores():
    from panogenpp.quality import fit_probe, room_probe

    # features without any room signal, more dimensions than views: a probe that saw the scored views
    # memorises them (1.0), the cross-fitted one is at chance
    g = np.random.default_rng(3)
    keys = [(h, f"v{i}", 0) for h in "ABC" for i in range(20)]
    labels = g.permutation(np.repeat([0, 1], 30))
    rooms = {k: ("kitchen", "bedroom")[y] for k, y in zip(keys, labels)}
    emb = g.normal(size=(60, 200))
    y = np.array([sorted({"kitchen", "bedroom"}).index(rooms[k]) for k in keys])
    assert (fit_probe(emb, y, 2, 1e-3, 200)(emb).argmax(1) == y).mean() == 1.0  # what training on it gives
    out, _ = room_probe({"_emb": emb, "_views": keys}, [], rooms, 1e-3, 200)
    assert 0.25 < out["original"]["room_acc"] < 0.75
    # house C carries a label the others never show: its probe, trained on A and B, cannot name it
    rooms_c = {**rooms, **{k: "office" for k in keys if k[0] == "C"}}
    sep = np.c_[[{"kitchen": 1, "bedroom": -1, "office": 0}[rooms_c[k]] for k in keys], np.zeros((60, 1))]
    out, _ = room_probe({"_emb": sep, "_views": keys}, [], rooms_c, 1e-3, 200)
    assert out["original"]["room_acc"] == pytest.approx(40 / 60)


def test_view_rooms_labels_a_view_by_the_room_it_mostly_shows(tmp_path):
    import json

    from panogenpp.quality import view_rooms

    meta = tmp_path / "v1" / "scans" / "s1" / "world_metadata.json"
    meta.parent.mkdir(parents=True)
    views = [{"view": 0, "room": "bedroom", "rooms": {"bedroom": 0.9, "kitchen": 0.1}},
             {"view": 1, "room": "bedroom", "rooms": {"bedroom": 0.3, "kitchen": 0.7}}]  # through a doorway
    meta.write_text(json.dumps({"scan": "s1", "views": {"vp": views}}))
    assert view_rooms(tmp_path, ["s1"]) == {("s1", "vp", 0): "bedroom", ("s1", "vp", 1): "kitchen"}
    with pytest.raises(PanogenError, match="s2/world_metadata.json: world metadata not found"):
        view_rooms(tmp_path, ["s2"])

"""Environment generation: masks, canvases, both settings, determinism and resume."""
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from panogenpp import geometry as G
from panogenpp.generation import (FIRST_VIEW, EnvironmentGenerator, Panorama, commit_scan, generate_scan,
                                  outpaint_canvas, outpaint_order, reproject, select_viewpoints)
from panogenpp.errors import PanogenError
from panogenpp.masks import COVERAGE, centre_crop, make_mask

W, H = 64, 48
VFOV = math.radians(60)
VIEWS = dict(width=W, height=H, vfov=60)


def test_prm_keeps_a_128_crop_of_512_scaled_with_the_view():
    m = make_mask("PRM", 512, 512, np.random.default_rng(0))
    assert (m == 0).sum() == 128 * 128 and m[192:320, 192:320].max() == 0 and m[0, 0] == 1
    top, left, ch, cw = centre_crop(96, 128)
    assert (ch, cw) == (24, 32) and (top, left) == (36, 48)


@pytest.mark.parametrize("strategy", ["SRM", "ERM"])
def test_random_rectangle_masks_cover_their_range(strategy):
    lo, hi = COVERAGE[strategy]
    fracs = [make_mask(strategy, 96, 128, np.random.default_rng(s)).mean() for s in range(1000)]
    assert min(fracs) >= lo and max(fracs) <= hi
    assert np.ptp(fracs) > 0.1  # really random


def test_him_masks_one_half():
    for s in range(1000):
        m = make_mask("HIM", 96, 128, np.random.default_rng(s))
        assert m.mean() == 0.5
        assert any(np.array_equal(m, ref) for ref in (np.kron([[1, 0]], np.ones((96, 64))),
                                                       np.kron([[0, 1]], np.ones((96, 64))),
                                                       np.kron([[1], [0]], np.ones((48, 128))),
                                                       np.kron([[0], [1]], np.ones((48, 128)))))


def test_reprojecting_a_view_onto_itself_is_the_identity():
    img = np.random.default_rng(0).integers(0, 255, (H, W, 3)).astype(np.uint8)
    out, valid = reproject(img, 14, 14, VFOV)
    assert valid.all() and np.abs(out - img).max() < 1e-6


def test_canvases_keep_half_of_the_source_on_the_right_side():
    img = np.full((H, W, 3), 200, np.uint8)
    canvas, mask = outpaint_canvas([(img, 12, "left")], 13, VFOV, 0.5, "reproject")
    assert 0.45 < 1 - mask.mean() <= 0.5 and mask[:, -1].min() == 1 and mask[H // 2, 0] == 0
    assert np.all(canvas[mask == 0] == 200) and np.all(canvas[mask == 1] == 0)
    up, mask_up = outpaint_canvas([(img, 12, "bottom")], 24, VFOV, 0.5, "reproject")
    assert 0.45 < 1 - mask_up.mean() <= 0.5 and mask_up[0].min() == 1 and mask_up[-1, W // 2] == 0
    # loop closure: view 23 keeps a quarter from view 22 (left) and a quarter from view 12 (right)
    a, b = np.full((H, W, 3), 50, np.uint8), np.full((H, W, 3), 150, np.uint8)
    c, m = outpaint_canvas([(a, 22, "left"), (b, 12, "right")], 23, VFOV, 0.5, "reproject")
    assert np.all(c[:, :W // 5][m[:, :W // 5] == 0] == 50) and np.all(c[:, -W // 5:][m[:, -W // 5:] == 0] == 150)
    assert m[:, W // 2].min() == 1 and 0.45 < 1 - m.mean() <= 0.5


def test_a_shift_canvas_is_panogens_construction_pixel_for_pixel():
    """PanoGen's canvas, built here with PIL as its image_outpainting.py does: a white 512 x 512
    image with the source pasted in, shifted by 256 px away from the new content; masked where white."""
    from PIL import Image

    src = np.random.default_rng(3).integers(0, 255, (512, 512, 3)).astype(np.uint8)
    im = Image.fromarray(src)
    # side of the target the source borders -> (crop box of the source, where it is pasted, the mask's white box)
    cases = {"left": ((256, 0, 512, 512), (0, 0), (256, 0, 512, 512)),     # moving right
             "right": ((0, 0, 256, 512), (256, 0), (0, 0, 256, 512)),      # moving left
             "top": ((0, 256, 512, 512), (0, 0), (0, 256, 512, 512)),      # moving down
             "bottom": ((0, 0, 512, 256), (0, 256), (0, 0, 512, 256))}     # moving up
    for side, (crop, at, masked) in cases.items():
        ref = Image.new("RGB", (512, 512), "white")
        ref.paste(im.crop(crop), at)
        ref_mask = Image.new("L", (512, 512), 0)
        ref_mask.paste(255, masked)
        canvas, mask = outpaint_canvas([(src, 12, side)], 13, VFOV, 0.5, "shift")
        assert np.array_equal(canvas, np.asarray(ref)), side
        assert np.array_equal(mask, np.asarray(ref_mask) / 255.0), side
    # two sources (a closed loop) keep a quarter each, the first one's band wins nowhere else
    a, b = np.full((8, 8, 3), 50, np.uint8), np.full((8, 8, 3), 150, np.uint8)
    c, m = outpaint_canvas([(a, 22, "left"), (b, 12, "right")], 23, VFOV, 0.5, "shift")
    assert (c[:, :2] == 50).all() and (c[:, -2:] == 150).all() and (c[:, 2:6] == 255).all()
    assert m[:, 2:6].all() and not m[:, :2].any() and not m[:, -2:].any()
    with pytest.raises(PanogenError, match="generate.canvas: 'slide'"):
        outpaint_canvas([(a, 12, "left")], 13, VFOV, 0.5, "slide")


def test_outpaint_order_makes_every_view_once_after_its_source():
    for closure in (False, True):
        order = outpaint_order(closure)
        made = [FIRST_VIEW]
        for dst, srcs in order:
            assert all(s in made for s, _ in srcs)
            made.append(dst)
        assert sorted(made) == list(range(36))
        assert [d for d, _ in order[:11]] == list(range(13, 24))
        assert (len(order[10][1]) == 2) == closure


@pytest.fixture(scope="module")
def gens(tiny_bases):
    cfg = dict(steps=2, guidance_scale=3.0, batch_size=12, group_size=2, keep=0.5,
               canvas="reproject", loop_closure=True,
               mask_strategy="PRM", paste_back=True, frame=None, schedulers={"text2img": None, "inpaint": None})
    return {s: EnvironmentGenerator(s, s, _diffusion(tiny_bases), None, cfg, VIEWS, 0) for s in ("inpaint", "outpaint")}


def _diffusion(bases):
    return dict(text2img=str(bases / "text2img"), inpaint=str(bases / "inpaint"), device="cpu", dtype="float32",
                attention="sdpa", vae_slicing=True)


@pytest.fixture(scope="module")
def panos():
    g = np.random.default_rng(1)
    caps = [f"a photo of a {'kitchen' if i % 2 else 'bedroom'}" for i in range(36)]
    return [Panorama("scanA", f"vp{k}", caps, g.integers(0, 255, (36, H, W, 3)).astype(np.uint8)) for k in range(3)]


def test_inpainting_setting_keeps_the_centre_crop_and_is_deterministic(gens, panos):
    out = gens["inpaint"].generate(panos[:2])
    top, left, ch, cw = centre_crop(H, W)
    for o, p in zip(out, panos):
        assert o.shape == (36, H, W, 3)
        assert np.array_equal(o[:, top:top + ch, left:left + cw], p.views[:, top:top + ch, left:left + cw])
        assert not np.array_equal(o[:, 0], p.views[:, 0])  # the periphery is new
    again = gens["inpaint"].generate(panos[:2])
    assert all(np.array_equal(a, b) for a, b in zip(out, again))


@pytest.mark.parametrize("setting, canvas", [("inpaint", "reproject"),
                                             ("outpaint", "reproject"), ("outpaint", "shift")])
def test_pipelines_draw_at_the_frame_and_views_come_back_at_their_size(gens, panos, tiny_bases, setting, canvas):
    """generate.frame (SD 2.1's 512 x 512 at full size): every pipeline call is at the frame, every
    view comes back at the views' size; PRM's mask keeps PRM_CROP of the frame's sides (128 of 512),
    and inpainting pastes the original's centre crop back exactly at the view size."""
    from panogenpp.masks import PRM_CROP

    frame = (2 * W, 2 * H + 8)  # another aspect too: views are squeezed into the frame, as 640x480 into 512x512
    cfg = {**gens[setting].cfg, "frame": list(frame), "canvas": canvas}
    g = EnvironmentGenerator(setting, setting, _diffusion(tiny_bases), None, cfg, VIEWS, 0)
    calls, run = [], g._run

    def spy(pipe, prompts, keys, **images):  # every image going in and coming out of a pipeline
        calls.extend(im.size for ims in images.values() for im in ims)
        out = run(pipe, prompts, keys, **images)
        calls.extend((o.shape[1], o.shape[0]) for o in out)
        return out
    g._run = spy
    out = g.generate(panos[:1])[0]
    assert calls and set(calls) == {frame}
    assert out.shape == (36, H, W, 3) and g.describe()["frame"] == list(frame)
    if setting == "inpaint":
        m = make_mask("PRM", frame[1], frame[0], None)
        assert (m == 0).sum() == round(frame[0] * PRM_CROP) * round(frame[1] * PRM_CROP)
        top, left, ch, cw = centre_crop(H, W)
        crop = (slice(None), slice(top, top + ch), slice(left, left + cw))
        assert np.array_equal(out[crop], panos[0].views[crop])
        assert not np.array_equal(out[:, 0], panos[0].views[:, 0])
    else:  # not the frame-size generation of the same noise simply cut down
        same = EnvironmentGenerator(setting, setting, _diffusion(tiny_bases), None, {**cfg, "frame": None}, VIEWS, 0)
        assert not np.array_equal(same.generate(panos[:1])[0], out)


def test_sets_of_one_setting_share_their_noise(gens, panos, tiny_bases):
    """Common random numbers: a set differs from another of its setting only by its models."""
    g = gens["outpaint"]
    mine = g.generate(panos[:1])[0]
    twin = EnvironmentGenerator("panogen", "outpaint", _diffusion(tiny_bases), None, g.cfg, VIEWS, 0)
    assert np.array_equal(twin.generate(panos[:1])[0], mine)
    other_seed = EnvironmentGenerator("panogen", "outpaint", _diffusion(tiny_bases), None, g.cfg, VIEWS, 1)
    assert not np.array_equal(other_seed.generate(panos[:1])[0], mine)


def test_a_set_of_panogens_settings_uses_and_records_them(gens, panos, tiny_bases, tmp_path):
    """The panogen set's canvas, loop closure, paste_back and scheduler (config.yaml's, PanoGen's
    image_outpainting.py): its canvases are PanoGen's shifted ones, its text-to-image model samples
    with Euler, each view is saved as the pipeline drew it (the kept band redrawn, not pasted back),
    and generation.json says so."""
    from panogenpp.config import load_config
    from panogenpp.experiments import generated_sets, set_settings

    cfg = load_config()
    gcfg, dcfg = set_settings(cfg, generated_sets(cfg)["panogen"])
    assert (gcfg["canvas"], gcfg["loop_closure"], gcfg["paste_back"]) == ("shift", False, False)
    assert dcfg == cfg["diffusion"]
    gcfg = {**gens["outpaint"].cfg, **{k: gcfg[k] for k in ("canvas", "loop_closure", "paste_back", "schedulers")}}
    pg = EnvironmentGenerator("panogen", "outpaint", _diffusion(tiny_bases), None, gcfg, VIEWS, 0)
    own = type(gens["outpaint"].inpaint.scheduler).__name__  # the inpainting model keeps its own
    assert pg.schedulers == {"text2img": "EulerDiscreteScheduler", "inpaint": own}
    assert type(gens["outpaint"].text2img.scheduler).__name__ != "EulerDiscreteScheduler"
    drawn, run = {}, pg._run

    def spy(pipe, prompts, keys, **images):  # what the pipeline returned for each view
        out = run(pipe, prompts, keys, **images)
        drawn.update({k[-1]: o for k, o in zip(keys, out)})
        return out
    pg._run = spy
    out = pg.generate(panos[:1])[0]
    assert sorted(drawn) == list(range(36)) and all(np.array_equal(out[ix], drawn[ix]) for ix in drawn)
    for dst, srcs in outpaint_order(False):  # the kept band is the model's drawing of the slid source
        canvas, mask = outpaint_canvas([(out[s], s, side) for s, side in srcs], dst, VFOV, 0.5, "shift")
        kept = mask == 0
        assert kept.sum() == H * W // 2 and not np.array_equal(out[dst][kept], canvas[kept]), dst
    pasted = EnvironmentGenerator("panogen", "outpaint", _diffusion(tiny_bases), None, {**gcfg, "paste_back": True},
                                  VIEWS, 0).generate(panos[:1])[0]
    canvas, mask = outpaint_canvas([(pasted[12], 12, "left")], 13, VFOV, 0.5, "shift")
    assert np.array_equal(pasted[13][mask == 0], canvas[mask == 0])  # paste_back true: exactly the source's
    views_dir, caps, vps = _scan_inputs(panos[:1], tmp_path)
    generate_scan(pg, "scanA", vps[:1], caps, views_dir, "png", tmp_path / "scanA", progress=False)
    record = json.loads((tmp_path / "scanA" / vps[0] / "generation.json").read_text())
    assert {k: record[k] for k in ("canvas", "loop_closure", "paste_back", "schedulers", "models")} == {
        "canvas": "shift", "loop_closure": False, "paste_back": False, "schedulers": pg.schedulers,
        "models": {"inpaint": str(tiny_bases / "inpaint"), "text2img": str(tiny_bases / "text2img")}}
    with pytest.raises(PanogenError,
                       match=r"generate.sets.x.schedulers.text2img .*'Euler' is not a diffusers scheduler"):
        EnvironmentGenerator("x", "outpaint", _diffusion(tiny_bases), None,
                             {**gcfg, "schedulers": {"text2img": "Euler", "inpaint": None}}, VIEWS, 0)


@pytest.mark.parametrize("overlay", [(), ("configs/real.yaml",)])
def test_panogen_and_panogenpp_outpainting_differ_by_adapters_and_base_models_alone(overlay):
    """The paper's Fig. 2: PanoGen++ outpainting follows PanoGen's procedure. The outpaint set's generate
    settings are the panogen set's, key for key; its spec differs by the adapters and its label, its
    base models (configs/real.yaml) by the inpainting model only. The reprojecting set is an extra set,
    in no table, with another canvas, loop closure and paste-back and otherwise outpaint's settings."""
    from dataclasses import fields

    from panogenpp.config import load_config
    from panogenpp.experiments import experiments, generated_sets, set_settings, table_rows

    cfg = load_config(*overlay)
    sets = generated_sets(cfg)
    (pg_gen, pg_models), (op_gen, op_models) = (set_settings(cfg, sets[s]) for s in ("panogen", "outpaint"))
    assert pg_gen == op_gen
    assert (pg_gen["canvas"], pg_gen["loop_closure"], pg_gen["paste_back"]) == ("shift", False, False)
    assert pg_gen["schedulers"] == {"text2img": "EulerDiscreteScheduler", "inpaint": None}
    pg, op = sets["panogen"], sets["outpaint"]
    differ = {f.name for f in fields(pg) if getattr(pg, f.name) != getattr(op, f.name)}
    assert differ == ({"adapters", "label", "models"} if overlay else {"adapters", "label"})
    assert {k for k in pg_models if pg_models[k] != op_models[k]} == ({"inpaint"} if overlay else set())
    rp_gen = set_settings(cfg, sets["reproject"])[0]
    assert {k for k in op_gen if op_gen[k] != rp_gen[k]} == {"canvas", "loop_closure", "paste_back"}
    assert sets["reproject"].adapters and "reproject" not in cfg["generate"]["sets"]
    assert [e for _, e in table_rows(cfg, "r2r")] == ["none", "panogen-p30", "inpaint-p50", "outpaint-p50"]
    assert experiments(cfg)["reproject-p50"] == {"set": "reproject", "replace_prob": 0.5, "finetune": {}}


def test_outpainting_setting_grows_a_consistent_panorama(gens, panos):
    out = gens["outpaint"].generate(panos[:2])[0]
    assert out.shape == (36, H, W, 3)
    # every canvas's kept pixels are the source view's reprojection, pasted back exactly
    for dst, srcs in outpaint_order(True):
        canvas, mask = outpaint_canvas([(out[s], s, side) for s, side in srcs], dst, VFOV, 0.5, "reproject")
        assert np.array_equal(out[dst][mask == 0], canvas[mask == 0]), dst


def _scan_inputs(panos, tmp_path):
    from PIL import Image

    views_dir = tmp_path / "views"
    for p in panos:
        (views_dir / "scanA" / p.viewpoint).mkdir(parents=True)
        for ix in range(36):
            Image.fromarray(p.views[ix]).save(views_dir / "scanA" / p.viewpoint / f"{ix}.png")
    caps = {(p.viewpoint, ix): p.captions[ix] for p in panos for ix in range(36)}
    return views_dir, caps, [p.viewpoint for p in panos]


def _killed_after_first_group(gen, vps, caps, views_dir, part) -> Path:
    """Run generate_scan into `part` and kill it after its first group; returns the staging folder."""
    real, calls = gen.generate, []

    def dying(group):
        calls.append(len(group))
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(group)

    gen.generate = dying
    try:
        with pytest.raises(KeyboardInterrupt):
            generate_scan(gen, "scanA", vps, caps, views_dir, "png", part, progress=False)
    finally:
        gen.generate = real
    return part.parent / f".{part.name}.partial"


def test_generate_scan_resumes_to_identical_bytes(gens, panos, tmp_path):
    views_dir, caps, vps = _scan_inputs(panos, tmp_path)
    gen = gens["inpaint"]
    full = tmp_path / "full"
    assert generate_scan(gen, "scanA", vps, caps, views_dir, "png", full, progress=False) == 3
    # a run killed after its first group ...
    part = tmp_path / "part"
    stage = _killed_after_first_group(gen, vps, caps, views_dir, part)
    first = {f: os.stat(f).st_mtime_ns for f in stage.rglob("*.png")}
    assert len(first) == 2 * 36
    # ... and restarted skips the finished group and ends byte-identical
    assert generate_scan(gen, "scanA", vps, caps, views_dir, "png", part, progress=False) == 1
    for f, t in first.items():
        assert os.stat(part / f.relative_to(stage)).st_mtime_ns == t
    assert sorted(p.relative_to(part) for p in part.rglob("*")) == sorted(p.relative_to(full) for p in full.rglob("*"))
    for f in full.rglob("*"):
        if f.is_file():
            assert (part / f.relative_to(full)).read_bytes() == f.read_bytes(), f


def test_an_uncommitted_scan_stays_staged_until_commit_scan(gens, panos, tmp_path):
    """A job of several scans (generate.job_per: set) commits them together at its end."""
    views_dir, caps, vps = _scan_inputs(panos, tmp_path)
    gen, out = gens["inpaint"], tmp_path / "scanA"
    assert generate_scan(gen, "scanA", vps, caps, views_dir, "png", out, progress=False, commit=False) == 3
    stage = out.parent / f".{out.name}.partial"
    assert not out.exists() and len(list(stage.rglob("*.png"))) == 3 * 36
    # a restarted job finds the scan finished in its staging folder and generates nothing
    assert generate_scan(gen, "scanA", vps, caps, views_dir, "png", out, progress=False, commit=False) == 0
    commit_scan(out)
    assert not stage.exists() and sorted(p.name for p in out.iterdir()) == vps
    assert len(list(out.rglob("*.png"))) == 3 * 36 and not list(out.rglob(".fingerprint"))


@pytest.mark.workflow  # four generation runs, two killed: the slow tier
def test_a_staging_folder_of_other_settings_or_inputs_is_not_resumed(gens, panos, tiny_bases, tmp_path):
    views_dir, caps, vps = _scan_inputs(panos, tmp_path)
    gen = gens["inpaint"]
    part = tmp_path / "part"
    _killed_after_first_group(gen, vps, caps, views_dir, part)
    more_steps = EnvironmentGenerator("inpaint", "inpaint", _diffusion(tiny_bases), None, {**gen.cfg, "steps": 3},
                                      VIEWS, 0)
    assert generate_scan(more_steps, "scanA", vps, caps, views_dir, "png", part, progress=False) == 3
    assert json.loads((part / "vp0" / "generation.json").read_text())["steps"] == 3
    # a rewritten view image of the scan (its inpainting input) counts as another run too
    _killed_after_first_group(gen, vps, caps, views_dir, tmp_path / "again")
    img = views_dir / "scanA" / "vp0" / "0.png"
    os.utime(img, ns=(img.stat().st_atime_ns, img.stat().st_mtime_ns + 10**9))
    assert generate_scan(gen, "scanA", vps, caps, views_dir, "png", tmp_path / "again", progress=False) == 3


def test_select_viewpoints_is_seeded():
    vps = [f"v{i}" for i in range(10)]
    a = select_viewpoints(vps, 3, 0, "s")
    assert len(a) == 3 and a == sorted(a) and a == select_viewpoints(vps, 3, 0, "s")
    assert select_viewpoints(vps, None, 0, "s") == sorted(vps)


def test_missing_caption_or_view_is_one_clear_error_before_generating(panos, tmp_path):
    from panogenpp.errors import PanogenError
    from panogenpp.generation import check_inputs

    caps = {(p.viewpoint, ix): "a photo" for p in panos for ix in range(36)}
    del caps[("vp1", 7)]
    captions_file = tmp_path / "scanA.jsonl"
    # a plain rerun would not caption again (the file exists): the message forces the file's job
    with pytest.raises(PanogenError, match=f"vp1 view 7; .*snakemake --cores 2 -f {re.escape(str(captions_file))} "):
        check_inputs("scanA", ["vp0", "vp1"], caps, tmp_path, "png", False, captions_file)
    caps[("vp1", 7)] = "a photo"
    with pytest.raises(PanogenError, match=r"vp0/0\.png"):
        check_inputs("scanA", ["vp0"], caps, tmp_path, "png", True, captions_file)


def test_adapter_that_does_not_fit_the_model(tiny_bases, tmp_path):
    import torch
    from safetensors.torch import save_file

    from panogenpp.errors import PanogenError

    bad = tmp_path / "bad"
    bad.mkdir()
    # LoRA matrices whose shapes do not match the UNet's attention layers
    save_file({"unet.down_blocks.1.attentions.0.transformer_blocks.0.attn1.to_q.lora_A.weight": torch.zeros(4, 999),
               "unet.down_blocks.1.attentions.0.transformer_blocks.0.attn1.to_q.lora_B.weight": torch.zeros(999, 4)},
              bad / "pytorch_lora_weights.safetensors")
    (bad / "adapter.json").write_text(json.dumps({"kind": "inpaint", "base": str(tiny_bases / "inpaint")}))
    diffusion = dict(text2img=str(tiny_bases / "text2img"), inpaint=str(tiny_bases / "inpaint"), device="cpu",
                     dtype="float32", attention="sdpa", vae_slicing=True)
    cfg = dict(steps=1, guidance_scale=1.0, batch_size=4, group_size=1, keep=0.5,
               canvas="reproject", loop_closure=False,
               mask_strategy="PRM", paste_back=True, frame=None, schedulers={"text2img": None, "inpaint": None})
    with pytest.raises(PanogenError, match="does not fit"):
        EnvironmentGenerator("x", "inpaint", diffusion, {"inpaint": str(bad)}, cfg, dict(width=W, height=H, vfov=60), 0)
    with pytest.raises(PanogenError, match="adapter missing"):
        EnvironmentGenerator("x", "inpaint", diffusion, {"inpaint": str(tmp_path / "none")}, cfg,
                             dict(width=W, height=H, vfov=60), 0)


@pytest.mark.parametrize("record, says", [
    ({"kind": "text2img", "base": "TEXT2IMG"}, "trained as the text2img adapter of TEXT2IMG, but given as the inpaint"),
    ({"kind": "inpaint", "base": "/elsewhere/sd-inpaint"},
     "trained as the inpaint adapter of /elsewhere/sd-inpaint, but"),
    (None, "file not found; check the path or give the inpaint adapter's folder"),
])
def test_adapter_of_another_kind_or_base_is_refused(tiny_bases, tmp_path, record, says):
    """A text-to-image adapter copied over the inpainting one's folder loads without a shape error at
    full size; its adapter.json tells them apart."""
    import torch
    from safetensors.torch import save_file

    from panogenpp.errors import PanogenError

    folder = tmp_path / "inpaint"
    folder.mkdir()
    save_file({"unet.x.lora_A.weight": torch.zeros(1, 1)}, folder / "pytorch_lora_weights.safetensors")
    if record is not None:
        record["base"] = record["base"].replace("TEXT2IMG", str(tiny_bases / "text2img"))
        (folder / "adapter.json").write_text(json.dumps(record))
    cfg = dict(steps=1, guidance_scale=1.0, batch_size=4, group_size=1, keep=0.5,
               canvas="reproject", loop_closure=False,
               mask_strategy="PRM", paste_back=True, frame=None, schedulers={"text2img": None, "inpaint": None})
    with pytest.raises(PanogenError) as err:
        EnvironmentGenerator("x", "inpaint", _diffusion(tiny_bases), {"inpaint": str(folder)}, cfg, VIEWS, 0)
    msg = str(err.value).replace(str(tiny_bases / "text2img"), "TEXT2IMG")
    assert "\n" not in msg and msg.startswith(f"{folder / 'adapter.json'}: ")
    assert re.search(says, msg), msg
    assert msg.endswith(f"give the inpaint adapter's folder, or retrain it on {tiny_bases / 'inpaint'}: "
                        f"snakemake --cores 2 -f {folder / 'adapter.json'} (your --configfile after it)")

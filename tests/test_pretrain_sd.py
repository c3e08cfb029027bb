"""The base-model pre-training tool (tools.pretrain_sd) end to end on a micro config, and the shared
resumable loop of the pre-training tools (tools.training)."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch
import yaml

from conftest import SMALL_DIFFUSION
from panogenpp.errors import PanogenError
from tools import pretrain_sd as pretrain
from tools.training import run_phase

ROOT = Path(__file__).resolve().parents[1]


def micro_config(tmp: Path) -> dict:
    cfg = yaml.safe_load((ROOT / "tools" / "configs" / "pretrain_sd.yaml").read_text())
    cfg.update(threads=1, work_dir=str(tmp / "work"), checkpoint_minutes=100)
    c = cfg["corpus"]
    c.update(cache_dir=str(tmp / "corpus"), width=32, height=24, supersample=1, workers=1)
    c["generic"].update(n_images=12, views_per_house=4)
    c["heldout"].update(n_images=4, views_per_house=2)
    for part, over in SMALL_DIFFUSION.items():
        cfg["models"][part].update(over)
    for p in cfg["phases"]:
        p.update(max_steps=3, warmup_steps=1, minutes=5, batch_size=4)
    phase(cfg, "vae")["crop"] = [16, 16]
    cfg["samples"].update(steps=1, seeds=[0], prompts=cfg["samples"]["prompts"][:1])
    return cfg


def phase(cfg: dict, name: str) -> dict:
    return next(p for p in cfg["phases"] if p["name"] == name)


def unet_weights(folder: Path) -> dict:
    from safetensors.torch import load_file

    return load_file(folder / "unet" / "diffusion_pytorch_model.safetensors")


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pretrain")
    cfg = micro_config(tmp)
    (tmp / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    assert pretrain.main(["--config", str(tmp / "cfg.yaml"), "--out", str(tmp / "out")]) == 0
    return tmp, cfg


def test_all_phases_write_loadable_folders_and_metrics(first_run):
    import json

    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline

    tmp, cfg = first_run
    out = tmp / "out"
    m = json.loads((out / "metrics.json").read_text())
    for p in cfg["phases"]:
        assert m[p["name"]]["steps"] == 3, p["name"]
    assert (out / "samples.png").is_file() and (out / "inpaint_samples.png").is_file()
    t2i = StableDiffusionPipeline.from_pretrained(out / "text2img", torch_dtype=torch.float32)
    inp = StableDiffusionInpaintPipeline.from_pretrained(out / "inpaint", torch_dtype=torch.float32)
    assert t2i.unet.config.in_channels == 4 and inp.unet.config.in_channels == 9
    assert t2i.vae.config.scaling_factor == pytest.approx(m["vae"]["scaling_factor"], abs=1e-5)


def test_init_from_trains_only_the_later_phases(first_run):
    tmp, cfg = first_run
    cfg = copy.deepcopy(cfg)
    cfg["work_dir"] = str(tmp / "work2")  # no checkpoints: only --init-from can supply the earlier phases
    phase(cfg, "inpaint")["lr"] = 1e-2
    (tmp / "cfg2.yaml").write_text(yaml.safe_dump(cfg))
    first = tmp / "out"
    assert pretrain.main(["--config", str(tmp / "cfg2.yaml"), "--out", str(tmp / "out2"), "--no-samples",
                          "--init-from", str(first), "--start-phase", "inpaint"]) == 0
    a, b = unet_weights(first / "text2img"), unet_weights(tmp / "out2" / "text2img")
    assert all(torch.equal(a[k], b[k]) for k in a)  # the text-to-image UNet is the one loaded
    a, b = unet_weights(first / "inpaint"), unet_weights(tmp / "out2" / "inpaint")
    assert any(not torch.equal(a[k], b[k]) for k in a)  # the inpainting UNet was trained again
    assert not (tmp / "work2" / "vae.pt").exists() and (tmp / "work2" / "inpaint.pt").is_file()


def test_init_from_needs_a_start_phase(first_run, capsys):
    tmp, _ = first_run
    with pytest.raises(SystemExit):
        pretrain.main(["--config", str(tmp / "cfg.yaml"), "--init-from", str(tmp / "out")])
    assert "--init-from and --start-phase go together" in capsys.readouterr().err


def test_inpaint_offset_continues_the_loaded_inpainting_unet(first_run):
    tmp, cfg = first_run
    cfg = copy.deepcopy(cfg)
    cfg["work_dir"] = str(tmp / "work3")
    phase(cfg, "inpaint_offset")["lr"] = 1e-7  # so that the result stays next to where it started
    (tmp / "cfg3.yaml").write_text(yaml.safe_dump(cfg))
    first = tmp / "out"
    assert pretrain.main(["--config", str(tmp / "cfg3.yaml"), "--out", str(tmp / "out3"), "--no-samples",
                          "--init-from", str(first), "--start-phase", "inpaint_offset",
                          "--stop-after", "inpaint_offset"]) == 0
    loaded, new = unet_weights(first / "inpaint"), unet_weights(tmp / "out3" / "inpaint")
    # started from the text-to-image UNet, the 5 extra input channels would begin at zero
    k = "conv_in.weight"
    moved_before = (loaded[k][:, 4:].float().abs()).max()
    moved_now = (new[k].float() - loaded[k].float()).abs().max()
    assert moved_before > 0 and moved_now < moved_before / 10
    assert not (tmp / "work3" / "inpaint.pt").exists() and (tmp / "work3" / "inpaint_offset.pt").is_file()
    assert not (tmp / "work3" / "inpaint_offset2.pt").exists()  # --stop-after


def test_a_tokenizer_left_without_checkpoints_is_learned_anew(first_run):
    """A work_dir whose checkpoints were deleted keeps no stale vocabulary (e.g. of another corpus)."""
    from tools.tiny_sd import train_tokenizer

    tmp, cfg = first_run
    cfg = copy.deepcopy(cfg)
    cfg["work_dir"] = str(tmp / "work4")
    stale = train_tokenizer(["zebra xylophone quartz"] * 8, vocab_size=300, max_length=16)
    stale.save_pretrained(tmp / "work4" / "tokenizer")
    (tmp / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    assert pretrain.main(["--config", str(tmp / "cfg4.yaml"), "--out", str(tmp / "out4"), "--no-samples",
                          "--stop-after", "vae"]) == 0
    learned = (tmp / "work4" / "tokenizer" / "tokenizer.json").read_text()
    assert "zebra" not in learned and learned == (tmp / "work" / "tokenizer" / "tokenizer.json").read_text()


# ----------------------------------------------------------------------------- run_phase's checkpoints

PHASE = {"minutes": 5, "max_steps": 4, "warmup_steps": 1, "lr": 0.1, "ema_decay": 0.9}
CFG = {"seed": 3, "corpus": {"cache_dir": "a", "workers": 1, "n_images": 8}, "model": {"hidden": 2},
       "checkpoint_minutes": 100}


def fit_line(work: Path, pcfg: dict, cfg: dict = CFG) -> tuple[dict, list[int]]:
    """run_phase on a 1-d least-squares fit; returns its summary and the steps it ran."""
    torch.manual_seed(0)
    lin = torch.nn.Linear(1, 1)
    ran = []

    def step_fn(step):
        ran.append(step)
        x = torch.linspace(-1, 1, 8)[:, None]
        return (lin(x) - 3 * x).pow(2).mean(), {}

    s = run_phase("line", pcfg, cfg, "model", work, {"lin": lin},
                  [{"params": list(lin.parameters()), "lr": pcfg["lr"]}],
                  step_fn)
    return s, ran


def test_run_phase_resumes_only_its_own_settings(tmp_path):
    s, ran = fit_line(tmp_path, PHASE)
    assert s["steps"] == 4 and ran == [0, 1, 2, 3]
    # the same settings, another cache folder and render workers: done, nothing trained
    moved = {**CFG, "corpus": {**CFG["corpus"], "cache_dir": "b", "workers": 2}}
    s2, ran = fit_line(tmp_path, PHASE, moved)
    assert ran == [] and s2["resumed"] and s2["steps"] == 4
    # another learning rate or corpus: one error naming the checkpoint, the keys and the fixes; kept
    before = (tmp_path / "line.pt").read_bytes()
    for pcfg, cfg, key in (({**PHASE, "lr": 0.2}, CFG, "phase.lr"),
                           (PHASE, {**CFG, "corpus": {**CFG["corpus"], "n_images": 9}}, "corpus.n_images")):
        with pytest.raises(PanogenError) as e:
            fit_line(tmp_path, pcfg, cfg)
        msg = str(e.value)
        assert str(tmp_path / "line.pt") in msg and key in msg and "delete" in msg and "work_dir" in msg
    assert (tmp_path / "line.pt").read_bytes() == before


def test_run_phase_extends_a_finished_phase_when_max_steps_is_raised(tmp_path):
    fit_line(tmp_path, PHASE)
    s, ran = fit_line(tmp_path, {**PHASE, "max_steps": 7})
    assert ran == [4, 5, 6] and s["steps"] == 7
    s, ran = fit_line(tmp_path, {**PHASE, "max_steps": 7})  # and then it is done
    assert ran == [] and s["steps"] == 7

"""The real config's code paths on the real architectures: configs/real.yaml's caption, adaptation and
generation settings (BLIP-2 beam search, rank-64 LoRA with gradient checkpointing, guidance) run on
tools.standins' small stand-ins (every width published, every stack one layer deep) in float32, and
its bfloat16 settings (bf16 weights, bf16 mixed precision) on the tiny stand-ins (the same classes,
narrow widths), for one viewpoint's views (one view generated), by the functions the rules call; and a
model folder of another architecture, or with a part missing, stopped at start-up with one line. The
bf16 run is tiny because a CPU without bf16 units emulates bfloat16 about 7x slower than float32
(the published widths took 440 s in bf16 against 70 s in float32 on an AVX2-only CPU)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from panogenpp.config import check_models, load_config, merge
from panogenpp.errors import PanogenError
from tools import standins

ROOT = Path(__file__).resolve().parents[1]
SD21, SD2INP, BLIP2 = ("stabilityai/stable-diffusion-2-1-base", "stabilityai/stable-diffusion-2-inpainting",
                       "Salesforce/blip2-flan-t5-xxl")
SCAN, VP = "scanA", "vp0"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("standins")
    standins.build(out, [SD21, SD2INP, BLIP2], size="small")
    return out


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_standins")
    standins.build(out, [SD21, SD2INP, BLIP2], size="tiny", dtype="bfloat16")
    return out


def real_config(small: Path, tmp: Path) -> dict:
    """configs/real.yaml on this machine: the stand-ins' folders, the CPU, one viewpoint's work at a 64 px frame."""
    overlay = {"data_dir": str(tmp / "data"), "work_dir": str(tmp / "work"), "results_dir": str(tmp / "results"),
               "captions": {"model": str(small / BLIP2), "device": "cpu", "max_new_tokens": 3},
               "diffusion": {"text2img": str(small / SD21), "inpaint": str(small / SD2INP), "device": "cpu"},
               "adapt": {"steps": 1, "batch_size": 2, "resolution": [64, 64], "checkpoint_every": 1},
               "generate": {"steps": 1, "frame": [64, 64],
                            "sets": {"panogen": {"models": {"inpaint": str(small / SD2INP)}}}}}
    return merge(load_config(ROOT / "configs/real.yaml"), overlay)


def write_views(folder: Path) -> None:
    """One viewpoint's 36 views at R2R's 640 x 480."""
    g = np.random.default_rng(0)
    (folder / SCAN / VP).mkdir(parents=True)
    for ix in range(36):
        Image.fromarray(g.integers(0, 256, (480, 640, 3), dtype=np.uint8)).save(folder / SCAN / VP / f"{ix}.jpg")


FLOAT32 = {"captions": {"dtype": "float32"}, "diffusion": {"dtype": "float32"}, "adapt": {"mixed_precision": "no"}}


@pytest.mark.workflow
def test_the_real_paths_run_on_the_real_architectures(small, tmp_path):
    cfg = real_config(small, tmp_path)
    assert (cfg["captions"]["dtype"] == cfg["diffusion"]["dtype"] == "bfloat16"
            and cfg["adapt"]["mixed_precision"] == "bf16")
    run_the_real_paths(merge(cfg, FLOAT32), tmp_path, torch.float32)


def test_the_real_bf16_paths_run(tiny, tmp_path):
    run_the_real_paths(real_config(tiny, tmp_path), tmp_path, torch.bfloat16)


def run_the_real_paths(cfg: dict, tmp_path: Path, dtype: torch.dtype) -> None:
    """The captions, both adapters and one generated view of configs/real.yaml's settings in cfg, its
    models in `dtype`, as the rules make them."""
    from panogenpp.adapt import train_adapter, training_pairs
    from panogenpp.captions import caption_scan, captioner_fingerprint, make_captioner, read_captions
    from panogenpp.generation import EnvironmentGenerator

    assert cfg["adapt"]["rank"] == 64 and cfg["adapt"]["gradient_checkpointing"] and cfg["views"]["format"] == "jpg"
    assert cfg["captions"]["num_beams"] == 5 and cfg["generate"]["guidance_scale"] == 7.5
    check_models(cfg)  # the stand-ins pass the start-up checks the real folders get
    views = tmp_path / "views"
    write_views(views)

    # captions: the blip2 backend, 5 beams, as the captions rule makes them
    c = cfg["captions"]
    captions = tmp_path / "captions" / f"{SCAN}.jsonl"
    counts = caption_scan(make_captioner(c, cfg["seed"], None), SCAN, views, captions, c["batch_size"], progress=False,
                          fingerprint=captioner_fingerprint(c, cfg["seed"], None, SCAN))
    assert counts["captioned"] == 36
    rows = read_captions(captions)
    assert len(rows) == 36 and all(r["caption"].strip() for r in rows)

    # adaptation: both adapters, rank 64, the config's weights and mixed precision, gradient checkpointing
    acfg = {**cfg["adapt"], "device": cfg["diffusion"]["device"], "dtype": cfg["diffusion"]["dtype"]}
    pairs = training_pairs(views, [captions], acfg["max_panoramas"], cfg["seed"])
    assert len(pairs) == 36
    adapters = {}
    for kind in ("text2img", "inpaint"):
        out = tmp_path / "adapters" / kind
        info = train_adapter(cfg["diffusion"][kind], kind, pairs, acfg, out, cfg["seed"], progress=False)
        assert info["steps"] == 1 and np.isfinite(info["final_loss"])
        assert (out / "pytorch_lora_weights.safetensors").stat().st_size > 0
        adapters[kind] = str(out)

    # generation: PanoGen++ outpainting's models (both pipelines, both adapters), one view through the
    # inpainting pipeline with guidance, as every outpainting and inpainting step draws it (a whole panorama
    # is 36 such views)
    from panogenpp.masks import make_mask

    spec = cfg["generate"]["sets"]["outpaint"]
    gen = EnvironmentGenerator("outpaint", spec["setting"], cfg["diffusion"], adapters, cfg["generate"], cfg["views"],
                               cfg["seed"])
    assert gen.describe()["guidance_scale"] == 7.5 and set(gen.adapters) == {"text2img", "inpaint"}
    assert gen.inpaint.unet.dtype == gen.text2img.unet.dtype == gen.text2img.text_encoder.dtype == dtype
    view = np.asarray(Image.open(views / SCAN / VP / "0.jpg").resize((64, 64)))
    mask = make_mask("PRM", 64, 64, np.random.default_rng(0))
    (img,) = gen.inpaint_batch([((SCAN, VP, 0), rows[0]["caption"], view, mask)])
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 0


def snakemake_dry_run(tmp: Path, overlay: dict) -> subprocess.CompletedProcess:
    path = tmp / "overlay.yaml"
    path.write_text(json.dumps(overlay))  # JSON is YAML
    return subprocess.run([sys.executable, "-m", "snakemake", "-n", "--cores", "1", "--configfile",
                           str(ROOT / "configs/real.yaml"), str(path)], cwd=ROOT, capture_output=True, text=True)


def copy_json_only(src: Path, dst: Path) -> Path:
    """The folder's layout and JSON files (what the start-up check reads), without the weights."""
    shutil.copytree(src, dst, ignore=lambda d, names: [n for n in names if n.endswith((".safetensors", ".bin"))])
    return dst


def test_the_agent_tokenizer_fits_lxmert(tmp_path):
    """real.yaml's agent: bert-base-uncased's tokenizer (published size and special ids) and a DUET
    initialised from LXMERT, whose vocabulary must be the tokenizer's (one-layer stand-ins)."""
    from panogenpp.agent.model import DUET, DUETConfig
    from panogenpp.agent.text import load_tokenizer

    standins.build(tmp_path, ["bert-base-uncased", "unc-nlp/lxmert-base-uncased"], size="small")
    cfg = load_config(ROOT / "configs/real.yaml")["agent"]
    tok = load_tokenizer(tmp_path / "bert-base-uncased", cfg["model"]["max_text"])
    assert len(tok) == 30522
    assert tok.convert_tokens_to_ids(["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]) == [0, 100, 101, 102, 103]
    assert tok("a chair")["input_ids"][0] == 101 and tok("a chair")["input_ids"][-1] == 102
    model = {**cfg["model"], "lxmert_init": str(tmp_path / "unc-nlp/lxmert-base-uncased"), "text_layers": 1,
             "cross_layers": 1, "pano_layers": 1}
    # loads LXMERT into it: raises on a width, depth or vocabulary that does not fit
    DUET(DUETConfig.from_config(model, vocab_size=len(tok), feature_dim=512, logits_dim=1000, objects=False))


def test_a_folder_of_another_architecture_stops_with_one_line(small, tmp_path):
    cfg = real_config(small, tmp_path)
    bad = copy_json_only(small / SD21, tmp_path / "sd21-with-sd15-unet")
    unet = json.loads((bad / "unet/config.json").read_text())
    assert unet["cross_attention_dim"] == 1024  # SD 2.x's
    (bad / "unet/config.json").write_text(json.dumps({**unet, "cross_attention_dim": 768, "attention_head_dim": 8}))
    with pytest.raises(PanogenError) as err:
        check_models(merge(cfg, {"diffusion": {"text2img": str(bad)}}))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"config: diffusion.text2img: {bad}"
                                              f" (StableDiffusionPipeline) does not fit")
    assert "cross-attention width 768 against the text encoder's 1024" in msg

    # the text-to-image model given as the inpainting model: 4 input channels, not 9
    with pytest.raises(PanogenError, match=r"diffusion.inpaint: .*4 input channels where an inpainting model has 9"):
        check_models(merge(cfg, {"diffusion": {"inpaint": str(small / SD21)}}))
    # a BLIP-2 where CLIP is expected
    with pytest.raises(PanogenError, match=r"features.encoder: .* holds a 'blip-2' model where a CLIP"):
        check_models(merge(cfg, {"features": {"encoder": str(small / BLIP2)}}))


@pytest.mark.workflow
def test_a_missing_part_stops_the_workflow_before_any_job(small, tmp_path):
    bad = copy_json_only(small / SD2INP, tmp_path / "inpaint-without-vae")
    shutil.rmtree(bad / "vae")
    work = tmp_path / "work"
    r = snakemake_dry_run(tmp_path, {"data_dir": str(tmp_path / "data"), "work_dir": str(work),
                                     "results_dir": str(tmp_path / "results"),
                                     "world": load_config()["world"], "diffusion": {"inpaint": str(bad)}})
    assert r.returncode != 0
    out = r.stdout + r.stderr  # Snakemake's logger picks the stream
    lines = [line for line in out.splitlines() if "diffusion.inpaint" in line]
    assert len(lines) == 1 and f"diffusion.inpaint: {bad}: no vae/" in lines[0], out
    assert "Traceback" not in out and not work.exists() and not (tmp_path / "data").exists()

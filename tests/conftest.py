import copy
import hashlib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def test_config():
    return yaml.safe_load((ROOT / "configs" / "test.yaml").read_text())


@pytest.fixture(scope="session")
def world_dir(tmp_path_factory, test_config):
    """The tiny test world, written once through the library."""
    from panogenpp.world import plan, write_annotations, write_scan

    out = tmp_path_factory.mktemp("world")
    cfg = copy.deepcopy(test_config)
    for entry in plan(cfg["seed"], cfg["world"]):
        write_scan(cfg["seed"], cfg["world"], entry, out, progress=False)
    write_annotations(cfg["seed"], cfg["world"], out)
    return out


# Super-tiny random models of the real classes (diffusers UNet/VAE, CLIP text encoder and
# tokenizer), saved as Stable Diffusion folders: fast stand-ins for the committed base models.
SMALL_DIFFUSION = {
    "vae": {"block_out_channels": [8, 16, 16], "norm_num_groups": 8},
    "unet": {"block_out_channels": [16, 32, 32], "norm_num_groups": 8, "attention_head_dim": 2},
    "text": {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
             "vocab_size": 300},
}


@pytest.fixture(scope="session")
def tiny_bases(tmp_path_factory):
    import torch

    from panogenpp.diffusion.tiny import build_tiny_components, inpaint_unet_from, save_pipeline

    out = tmp_path_factory.mktemp("bases")
    torch.manual_seed(0)
    words = ["a photo of a kitchen with a stove", "a photo of a bedroom with a bed",
             "a photo of a bathroom with a toilet", "a photo of a living room with a sofa"]
    comps = build_tiny_components(SMALL_DIFFUSION, captions=words * 5)
    save_pipeline(out / "text2img", comps, inpainting=False, dtype=torch.float32)
    save_pipeline(out / "inpaint", {**comps, "unet": inpaint_unet_from(comps["unet"])}, inpainting=True,
                  dtype=torch.float32)
    return out


def output_hashes(base: Path) -> dict[str, str]:
    """sha256 of every workflow output under base/{data,work,results}: logs and benchmarks aside
    (they name paths and times), and the `*.fingerprint` sidecars of resumable outputs (hashes of
    the inputs' paths and mtimes, another value in every run by design)."""
    files = [p for top in ("data", "work", "results") for p in (base / top).rglob("*")
             if p.is_file() and "logs" not in p.relative_to(base).parts and p.suffix != ".fingerprint"]
    # generation.json names the adapters' folder: the run's own path, written as BASE
    return {str(p.relative_to(base)): hashlib.sha256(p.read_bytes().replace(str(base).encode(), b"BASE")).hexdigest()
            for p in files}

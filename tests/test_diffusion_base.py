"""The embedded default's pre-trained tiny base diffusion models (models/tiny-sd/) and their builders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tools import tiny_sd as tiny
from tools.pretrain_sd import psnr, random_masks
from tools.training import lr_factor

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models" / "tiny-sd"
CAPTION = "a photo of a kitchen with a stove and a refrigerator"


@pytest.fixture(scope="module")
def t2i():
    from diffusers import StableDiffusionPipeline

    pipe = StableDiffusionPipeline.from_pretrained(MODELS / "text2img", torch_dtype=torch.float32)
    pipe.set_progress_bar_config(disable=True)
    return pipe


@pytest.fixture(scope="module")
def inp():
    from diffusers import StableDiffusionInpaintPipeline

    pipe = StableDiffusionInpaintPipeline.from_pretrained(MODELS / "inpaint", torch_dtype=torch.float32)
    pipe.set_progress_bar_config(disable=True)
    return pipe


def test_folders_have_the_stabilityai_layout():
    for sub in ("text2img", "inpaint"):
        d = MODELS / sub
        assert (d / "model_index.json").is_file()
        for part in ("unet", "vae", "text_encoder", "tokenizer", "scheduler"):
            assert (d / part).is_dir(), f"{d / part} missing"
        assert not (d / "safety_checker").exists() and not (d / "feature_extractor").exists()


def test_loaded_components(t2i, inp):
    assert t2i.unet.config.in_channels == 4 and inp.unet.config.in_channels == 9
    assert t2i.unet.config.out_channels == inp.unet.config.out_channels == 4
    assert t2i.unet.dtype == torch.float32 and t2i.vae.dtype == torch.float32
    assert t2i.unet.config.cross_attention_dim == t2i.text_encoder.config.hidden_size
    assert t2i.vae.config.latent_channels == 4
    assert t2i.scheduler.config.prediction_type == "epsilon"
    assert t2i.vae_scale_factor == 2 ** (len(t2i.vae.config.block_out_channels) - 1)
    assert t2i.safety_checker is None and inp.safety_checker is None
    # both folders share the pre-trained VAE and text encoder
    for a, b in zip(t2i.vae.parameters(), inp.vae.parameters()):
        assert torch.equal(a, b)


def test_tokenizer_tokenizes_words_and_round_trips(t2i):
    tok = t2i.tokenizer
    ids = tok(CAPTION).input_ids
    special = {tok.bos_token_id, tok.eos_token_id, tok.pad_token_id}
    words = [i for i in ids if i not in special]
    assert ids[0] == tok.bos_token_id and ids[-1] == tok.eos_token_id
    assert len(words) >= len(CAPTION.split())  # real vocabulary, not just specials / unknowns
    assert tok.unk_token_id not in words
    assert tok.decode(ids, skip_special_tokens=True) == CAPTION
    padded = tok(CAPTION, padding="max_length", max_length=tok.model_max_length).input_ids
    assert len(padded) == tok.model_max_length == t2i.text_encoder.config.max_position_embeddings


@pytest.mark.workflow  # two fresh Python processes (torch imports): the slow tier
def test_bpe_merges_by_hand_and_same_bytes_in_every_process(tmp_path):
    """"aab" and "ab": (a, b</w>) occurs twice, so it merges first; then (a, ab</w>)."""
    import subprocess
    import sys

    from tools.tiny_sd import BOS, EOS, train_tokenizer

    tok = train_tokenizer(["aab", "AB"], vocab_size=1000, max_length=8)  # CLIP's normaliser lower-cases
    vocab = tok.get_vocab()
    assert len(vocab) == 2 + 256 + 1 + 2  # specials, byte alphabet, "b</w>", two merges
    assert sorted(vocab, key=vocab.get)[-3:] == ["b</w>", "ab</w>", "aab</w>"]
    assert tok.convert_ids_to_tokens(tok("aab ab").input_ids) == [BOS, "aab</w>", "ab</w>", EOS]
    assert tok.convert_ids_to_tokens(tok("bab").input_ids) == [BOS, "b", "ab</w>", EOS]  # an unseen word
    assert len(train_tokenizer(["aab", "ab"], vocab_size=260).get_vocab()) == 260  # stops at the size
    # tokenizers' BpeTrainer broke ties in hash-map order: another vocabulary in every process
    code = ("import sys; from tools.tiny_sd import train_tokenizer; "
            "train_tokenizer([f'a photo of a {w} with a {v}' for w in 'kitchen bedroom hall office'.split() "
            "for v in 'bed sofa sink stove lamp rug'.split()], 400).save_pretrained(sys.argv[1])")
    for name in ("a", "b"):
        subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], check=True)
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert "tokenizer.json" in files
    assert all((tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes() for f in files)


def test_text2img_two_steps(t2i):
    img = t2i(CAPTION, height=96, width=128, num_inference_steps=2, guidance_scale=3.0,
              generator=torch.Generator().manual_seed(0), output_type="np").images
    assert img.shape == (1, 96, 128, 3) and np.isfinite(img).all()
    assert 0 <= img.min() and img.max() <= 1


def test_inpaint_two_steps(inp):
    from PIL import Image

    image = Image.fromarray(np.full((96, 128, 3), 128, np.uint8))
    mask = np.zeros((96, 128), np.uint8)
    mask[24:72, 32:96] = 255
    img = inp(CAPTION, image=image, mask_image=Image.fromarray(mask), height=96, width=128, num_inference_steps=2,
              generator=torch.Generator().manual_seed(0), output_type="np").images
    assert img.shape == (1, 96, 128, 3) and np.isfinite(img).all()


def test_builders_produce_configured_shapes():
    cfg = {"vae": {"block_out_channels": [16, 32, 32], "norm_num_groups": 8},
           "unet": {"block_out_channels": [32, 32, 64], "norm_num_groups": 8},
           "text": {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
                    "max_length": 16, "vocab_size": 300}}
    c = tiny.build_tiny_components(cfg, captions=[CAPTION, "a photo of a bedroom with a bed"])
    assert c["tokenizer"].model_max_length == 16
    ids = c["tokenizer"]([CAPTION], padding="max_length", max_length=16, return_tensors="pt").input_ids
    h = c["text_encoder"](ids)[0]
    assert h.shape == (1, 16, 32)
    z = c["vae"].encode(torch.zeros(1, 3, 96, 128)).latent_dist.mean
    assert z.shape == (1, 4, 24, 32)  # factor 4
    assert c["vae"].decode(z).sample.shape == (1, 3, 96, 128)
    out = c["unet"](z, torch.tensor([10]), h).sample
    assert out.shape == z.shape


def test_inpaint_unet_from_starts_as_the_text2img_unet():
    torch.manual_seed(0)
    unet = tiny.build_unet({"block_out_channels": [32, 32, 64], "norm_num_groups": 8}, cross_attention_dim=16)
    iunet = tiny.inpaint_unet_from(unet)
    assert iunet.config.in_channels == 9
    z, h, t = torch.randn(1, 4, 8, 8), torch.randn(1, 5, 16), torch.tensor([500])
    extra = torch.randn(1, 5, 8, 8)
    with torch.no_grad():
        assert torch.allclose(unet(z, t, h).sample, iunet(torch.cat([z, extra], 1), t, h).sample, atol=1e-5)


def test_random_masks_kinds_and_grid():
    m = random_masks(np.random.default_rng(0), 200, 96, 128, full_prob=0.2)
    assert m.shape == (200, 1, 96, 128) and set(np.unique(m)) <= {0.0, 1.0}
    frac = m.mean(axis=(1, 2, 3))
    assert (frac == 1).any() and ((frac > 0) & (frac < 1)).sum() > 100
    # edges snap to the VAE grid: every 4x4 cell is constant
    cells = m.reshape(200, 1, 24, 4, 32, 4)
    assert (cells.min(axis=(3, 5)) == cells.max(axis=(3, 5))).all()


def test_psnr_and_lr_schedule_by_hand():
    a = torch.full((1, 3, 4, 4), -1.0)  # grey level 0
    b = a + 2 * 10 / 255  # 10 grey levels off everywhere -> 20 log10(255 / 10)
    assert float(psnr(a, b)) == pytest.approx(20 * np.log10(25.5), abs=0.05)
    assert lr_factor(0, 10, 100) == pytest.approx(0.1)
    assert lr_factor(10, 10, 100) == pytest.approx(1.0)
    assert lr_factor(100, 10, 100) == pytest.approx(0.1)


def test_vae_slicing_decodes_the_same_images():
    from panogenpp.diffusion.pipelines import load_pipeline

    sliced = load_pipeline(str(MODELS / "inpaint"), True, "cpu", "float32", "sdpa", vae_slicing=True)
    whole = load_pipeline(str(MODELS / "inpaint"), True, "cpu", "float32", "sdpa", vae_slicing=False)
    assert sliced.vae.use_slicing and not whole.vae.use_slicing
    z = torch.randn(3, 4, 24, 32, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        a, b = sliced.vae.decode(z).sample, whole.vae.decode(z).sample
    assert a.shape == (3, 3, 96, 128)
    assert torch.allclose(a, b, atol=1e-4)  # only the batching of the convolutions differs

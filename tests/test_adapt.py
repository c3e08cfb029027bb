"""LoRA domain adaptation (Algorithm 1) on tiny random models of the real classes."""
import copy
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from PIL import Image

from panogenpp import adapt as A

ROOT = Path(__file__).resolve().parents[1]
CAPTIONS = ["a photo of a kitchen with a stove", "a photo of a bedroom with a bed",
            "a photo of a bathroom with a toilet", "a photo of a living room with a sofa"]


@pytest.fixture(scope="module")
def bases(tiny_bases):
    return tiny_bases


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Two scans' views and caption JSONL files in the workflow's layouts."""
    root = tmp_path_factory.mktemp("data")
    views, caps = root / "views", root / "captions"
    caps.mkdir()
    g = np.random.default_rng(0)
    files = []
    for scan in ("scanA", "scanB"):
        lines = []
        for vp in ("vp1", "vp2"):
            (views / scan / vp).mkdir(parents=True)
            for ix in range(36):
                base = np.zeros((48, 64, 3)) + g.uniform(0, 255, 3)
                Image.fromarray(np.clip(base + g.normal(0, 10, base.shape), 0, 255).astype(np.uint8)).save(
                    views / scan / vp / f"{ix}.png")
                lines.append(json.dumps({"scan": scan, "viewpoint": vp, "view": ix, "caption": CAPTIONS[ix % 4]}))
        (caps / f"{scan}.jsonl").write_text("\n".join(lines) + "\n")
        files.append(caps / f"{scan}.jsonl")
    return views, files


def cfg(**kw):
    c = dict(device="cpu", dtype="float32", rank=4, alpha=4, dropout=0.0, unet_targets="self_attention",
             text_encoder=True, gradient_checkpointing=False, lr=1e-3, weight_decay=0.0, resolution=[64, 48], steps=4,
             grad_accum=1, batch_size=2, mixed_precision="no", mask_strategy="PRM",
             checkpoint_every=2, min_snr_gamma=None,
             noise_offset=0.0, max_panoramas=None)
    c.update(kw)
    return c


def _unet_out(unet, text_encoder, tokenizer, x, scale=None):
    ids = tokenizer(["a photo of a kitchen"], padding="max_length", max_length=tokenizer.model_max_length,
                    return_tensors="pt").input_ids
    kw = {"cross_attention_kwargs": {"scale": scale}} if scale is not None else {}
    with torch.no_grad():
        return unet(x, torch.tensor([500]), text_encoder(ids)[0], **kw).sample


def test_training_pairs_and_max_panoramas(data):
    views, files = data
    pairs = A.training_pairs(views, files, None, 0)
    assert len(pairs) == 2 * 2 * 36
    assert pairs[0][0].name == "0.png" and pairs[0][1] == CAPTIONS[0]
    some = A.training_pairs(views, files, 3, 0)
    assert len(some) == 3 * 36
    assert len({p[0].parent for p in some}) == 3
    assert some == A.training_pairs(views, files, 3, 0)  # seeded


@pytest.mark.workflow  # a LoRA training of its own: the slow tier
def test_frozen_base_is_bit_identical_and_loss_falls(bases, data, tmp_path):
    views, files = data
    pairs = A.training_pairs(views, files, 1, 0)[:2]  # overfit two pairs
    m = A.load_models(str(bases / "text2img"))
    before = {k: v.clone() for mod in (m.unet, m.text_encoder, m.vae) for k, v in mod.state_dict().items()}
    # 60 steps at 32x32, lr 3e-2: the loss falls about as far as 150 steps at 64x48, lr 1e-2 (a fifth of the work)
    c = cfg(steps=60, lr=3e-2, rank=8, alpha=8, checkpoint_every=1000, resolution=[32, 32])
    probe = torch.randn(1, 4, 12, 16, generator=torch.Generator().manual_seed(1))

    def fixed_loss():
        g = torch.Generator().manual_seed(5)
        images, caps = A.load_batch(pairs, [0, 1], 32, 32)
        total = 0.0
        for _ in range(8):
            t = torch.randint(0, 1000, (2,), generator=g)
            noise = torch.randn(2, 4, 8, 8, generator=g)
            with torch.no_grad():
                x, lat = A.unet_inputs(m, images, noise, t, None)
                ids = m.tokenizer(caps, padding="max_length", max_length=m.tokenizer.model_max_length,
                                  return_tensors="pt").input_ids
                total += float(A.loss_fn(m.scheduler, m.unet(x, t, m.text_encoder(ids)[0]).sample, lat, noise, t, None))
        return total / 8

    base_loss = fixed_loss()
    base_out = _unet_out(m.unet, m.text_encoder, m.tokenizer, probe)
    A.fit(m, "text2img", pairs, c, tmp_path / "a", seed=0, progress=False)
    for mod in (m.unet, m.text_encoder, m.vae):
        for k, v in mod.state_dict().items():
            if "lora_" not in k:
                key = k.replace(".base_layer", "")
                assert torch.equal(v, before[key]), k
    m.unet.eval()
    m.text_encoder.eval()
    after = fixed_loss()
    print("fixed-draw loss", base_loss, "->", after)
    assert after < 0.95 * base_loss  # measured 1.061 -> 0.986 (self-attention LoRA on a random base)
    assert not torch.allclose(_unet_out(m.unet, m.text_encoder, m.tokenizer, probe), base_out, atol=1e-4)
    rows = (tmp_path / "a" / "loss.csv").read_text().splitlines()
    assert rows[0] == "step,loss" and len(rows) == 61 and (tmp_path / "a" / "loss.png").stat().st_size > 1000


@pytest.mark.workflow  # a LoRA training of its own: the slow tier
def test_saved_adapter_loads_into_the_pipelines(bases, data, tmp_path):
    from diffusers import StableDiffusionInpaintPipeline, StableDiffusionPipeline

    views, files = data
    pairs = A.training_pairs(views, files, None, 0)
    info = A.train_adapter(str(bases / "text2img"), "text2img", pairs, cfg(steps=3, lr=1e-2), tmp_path / "t2i", 0,
                           progress=False)
    assert info["steps"] == 3 and json.loads((tmp_path / "t2i" / "adapter.json").read_text())["kind"] == "text2img"
    assert not (tmp_path / "t2i" / "checkpoints").exists()
    from safetensors.torch import load_file
    probe = torch.randn(1, 4, 12, 16, generator=torch.Generator().manual_seed(2))
    pipe = StableDiffusionPipeline.from_pretrained(bases / "text2img", safety_checker=None,
                                                   requires_safety_checker=False)
    pipe.set_progress_bar_config(disable=True)

    def generate(**kw):
        return pipe("a photo of a kitchen", num_inference_steps=2, height=48, width=64, output_type="np",
                    generator=torch.Generator().manual_seed(0), **kw).images

    base_out = _unet_out(pipe.unet, pipe.text_encoder, pipe.tokenizer, probe)
    base_image = generate()
    pipe.load_lora_weights(tmp_path / "t2i")
    # the adapter at scale 0 reproduces the base output exactly; at scale 1 it changes it
    assert np.array_equal(generate(cross_attention_kwargs={"scale": 0.0}), base_image)
    assert not np.allclose(generate(), base_image, atol=1e-4)
    keys = load_file(tmp_path / "t2i" / A.ADAPTER_FILE).keys()
    assert any(k.startswith("unet.") for k in keys) and any(k.startswith("text_encoder.") for k in keys)
    assert all("lora" in k for k in keys)
    adapted = _unet_out(pipe.unet, pipe.text_encoder, pipe.tokenizer, probe)
    assert not torch.allclose(adapted, base_out, atol=1e-5)
    # save -> load reproduces outputs: a second load gives the same adapted output
    again = StableDiffusionPipeline.from_pretrained(bases / "text2img", safety_checker=None,
                                                    requires_safety_checker=False)
    again.load_lora_weights(tmp_path / "t2i")
    assert torch.allclose(_unet_out(again.unet, again.text_encoder, again.tokenizer, probe), adapted, atol=1e-6)
    # the 4-channel adapter loads into the 9-channel inpainting UNet: the attention layers match
    inp = StableDiffusionInpaintPipeline.from_pretrained(bases / "inpaint", safety_checker=None,
                                                         requires_safety_checker=False)
    x9 = torch.randn(1, 9, 12, 16, generator=torch.Generator().manual_seed(3))
    plain = _unet_out(inp.unet, inp.text_encoder, inp.tokenizer, x9)
    inp.load_lora_weights(tmp_path / "t2i")
    assert not torch.allclose(_unet_out(inp.unet, inp.text_encoder, inp.tokenizer, x9), plain, atol=1e-5)


def _lora_modules(model) -> set[str]:
    """The names of a model's modules that carry a LoRA adapter."""
    return {n.removesuffix(".lora_A") for n, _ in model.named_modules() if n.endswith(".lora_A")}


@pytest.mark.parametrize("targets, blocks", [("self_attention", ("attn1",)), ("all_attention", ("attn1", "attn2"))])
def test_lora_modules_are_the_configured_attention_projections(bases, tmp_path, targets, blocks):
    """adapt.unet_targets self_attention (the paper's Section 3.2): exactly the UNet's attn1 q, k, v and
    out projections, no cross-attention (attn2); the text encoder's are its self-attention's. The
    saved file loads with pipe.load_lora_weights onto the same modules."""
    from diffusers import StableDiffusionPipeline

    m = A.load_models(str(bases / "text2img"))
    projections = ("to_q", "to_k", "to_v", "to_out.0")
    self_attn = [n for n, _ in m.unet.named_modules() if n.endswith(".attn1")]  # one per transformer block
    want = {f"{n[:-1]}{b[-1]}.{p}" for n in self_attn for b in blocks for p in projections}
    assert len(self_attn) == 7 and {n for n, _ in m.unet.named_modules()} >= want  # the tiny UNet's blocks
    A.add_adapters(m, 4, 4, 0.0, True, 0, targets)
    assert _lora_modules(m.unet) == want
    te = {n.rpartition(".self_attn.")[0] for n in _lora_modules(m.text_encoder)}  # each layer's self-attention
    assert len(te) == m.text_encoder.config.num_hidden_layers
    assert _lora_modules(m.text_encoder) == {f"{layer}.self_attn.{p}" for layer in te
                                            for p in ("q_proj", "k_proj", "v_proj", "out_proj")}
    A._save_adapter(tmp_path, m, False, True)
    pipe = StableDiffusionPipeline.from_pretrained(bases / "text2img", safety_checker=None,
                                                   requires_safety_checker=False)
    pipe.load_lora_weights(tmp_path)
    assert _lora_modules(pipe.unet) == want and _lora_modules(pipe.text_encoder) == _lora_modules(m.text_encoder)
    with pytest.raises(A.PanogenError, match="adapt.unet_targets: 'attn2', expected self_attention or all_attention"):
        A.add_adapters(A.load_models(str(bases / "text2img")), 4, 4, 0.0, False, 0, "attn2")


def test_inpainting_batch_has_nine_channels_in_the_right_slots(bases):
    m = A.load_models(str(bases / "inpaint"))
    g = torch.Generator().manual_seed(0)
    images = torch.rand(2, 3, 48, 64, generator=g) * 2 - 1
    masks = torch.zeros(2, 1, 48, 64)
    masks[:, :, :, 32:] = 1  # right half to be generated
    noise = torch.randn(2, 4, 12, 16, generator=g)
    t = torch.tensor([10, 900])
    with torch.no_grad():
        x, latents = A.unet_inputs(m, images, noise, t, masks)
        sf = m.vae.config.scaling_factor
        expect_lat = m.vae.encode(images).latent_dist.mean * sf
        expect_masked = m.vae.encode(images * (masks < 0.5)).latent_dist.mean * sf
    assert x.shape == (2, 9, 12, 16)
    assert torch.allclose(x[:, :4], m.scheduler.add_noise(expect_lat, noise, t), atol=1e-6)
    assert torch.equal(x[:, 4], torch.cat([torch.zeros(2, 12, 8), torch.ones(2, 12, 8)], 2))
    assert torch.allclose(x[:, 5:], expect_masked, atol=1e-6)
    assert not torch.allclose(x[:, 5:], expect_lat, atol=1e-3)  # the masked half really is blanked


def test_adapter_kind_must_match_the_unet(bases, data, tmp_path):
    from panogenpp.errors import PanogenError

    views, files = data
    with pytest.raises(PanogenError, match="9"):
        A.train_adapter(str(bases / "text2img"), "inpaint", A.training_pairs(views, files, 1, 0), cfg(steps=1),
                        tmp_path / "x", 0, progress=False)


def test_min_snr_and_v_prediction_weighting(bases):
    m = A.load_models(str(bases / "text2img"))
    t = torch.tensor([999, 1])
    pred, lat, noise = torch.zeros(2, 4, 2, 2), torch.ones(2, 4, 2, 2), torch.ones(2, 4, 2, 2)
    plain = A.loss_fn(m.scheduler, pred, lat, noise, t, None)
    assert float(plain) == pytest.approx(1.0)
    abar = m.scheduler.alphas_cumprod[t]
    snr = abar / (1 - abar)
    expect = float((torch.clamp(snr, max=5.0) / snr).mean())
    assert float(A.loss_fn(m.scheduler, pred, lat, noise, t, 5.0)) == pytest.approx(expect, rel=1e-5)


def _adapt_cli(bases, data, out, config):
    views, files = data
    return subprocess.Popen([sys.executable, "-m", "panogenpp.adapt", "--base", str(bases / "inpaint"),
                             "--kind", "inpaint", "--views", str(views), "--captions", *map(str, files),
                             "--out", str(out), "--config", str(config)],
                            env={**os.environ, "OMP_NUM_THREADS": "1"}, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


@pytest.mark.workflow  # a LoRA training of its own: the slow tier
def test_killed_training_resumes_to_the_same_weights(bases, data, tmp_path, test_config):
    conf = copy.deepcopy(test_config)
    conf["adapt"].update(steps=8, checkpoint_every=2, batch_size=2, resolution=[64, 48], mask_strategy="SRM")
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(conf))
    # the uninterrupted run beside the one killed (one thread each: the two cores)
    full = _adapt_cli(bases, data, tmp_path / "full", config)
    killed = _adapt_cli(bases, data, tmp_path / "killed", config)
    ckpts = tmp_path / "killed" / "checkpoints"
    deadline = time.time() + 300
    while time.time() < deadline and not any(ckpts.glob("step_0000000[4-6].pt")):
        time.sleep(0.05)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert any(ckpts.glob("step_*.pt")), "killed after a checkpoint"
    assert not (tmp_path / "killed" / A.ADAPTER_FILE).exists()
    resumed = _adapt_cli(bases, data, tmp_path / "killed", config)
    assert full.wait(timeout=600) == 0, full.stderr.read().decode()[-2000:]
    assert resumed.wait(timeout=600) == 0, resumed.stderr.read().decode()[-2000:]
    from safetensors.torch import load_file
    a, b = load_file(tmp_path / "full" / A.ADAPTER_FILE), load_file(tmp_path / "killed" / A.ADAPTER_FILE)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert (tmp_path / "full" / "loss.csv").read_text() == (tmp_path / "killed" / "loss.csv").read_text()


def test_offset_noise_adds_one_constant_per_sample_and_channel():
    shape = (64, 4, 6, 8)
    plain = A.draw_noise(shape, torch.Generator().manual_seed(3))
    assert torch.equal(plain, torch.randn(shape, generator=torch.Generator().manual_seed(3)))
    offset = A.draw_noise(shape, torch.Generator().manual_seed(3), 0.5)
    delta = offset - plain  # the same first draw, then one constant per (sample, channel)
    assert torch.allclose(delta, delta[:, :, :1, :1].expand(shape), atol=1e-6)
    g = torch.Generator().manual_seed(3)
    torch.randn(shape, generator=g)
    assert torch.allclose(delta[:, :, 0, 0], 0.5 * torch.randn((64, 4), generator=g), atol=1e-6)


def test_adapter_training_uses_the_configured_offset(bases, data, tmp_path, monkeypatch):
    seen = []
    real = A.draw_noise
    monkeypatch.setattr(A, "draw_noise", lambda shape, g, offset=0.0: seen.append(offset) or real(shape, g, offset))
    pairs = A.training_pairs(*data, 1, 0)
    A.fit(A.load_models(str(bases / "text2img")), "text2img", pairs, cfg(steps=1, noise_offset=0.3), tmp_path / "a",
          seed=0, progress=False)
    assert seen == [0.3]


@pytest.mark.workflow  # a LoRA training of its own: the slow tier
def test_checkpoint_of_other_settings_is_not_resumed(bases, data, tmp_path, monkeypatch):
    pairs = A.training_pairs(*data, 1, 0)
    real_save = A._save_adapter

    def crash(*a, **k):
        raise KeyboardInterrupt  # as a kill after the last checkpoint

    monkeypatch.setattr(A, "_save_adapter", crash)
    with pytest.raises(KeyboardInterrupt):
        A.fit(A.load_models(str(bases / "text2img")), "text2img", pairs, cfg(steps=4), tmp_path / "out", 0, False)
    assert (tmp_path / "out" / "checkpoints" / "step_00000004.pt").is_file()
    monkeypatch.setattr(A, "_save_adapter", real_save)
    # the rank changed: resuming would fail on the LoRA shapes, or with equal shapes continue the old run
    A.fit(A.load_models(str(bases / "text2img")), "text2img", pairs, cfg(steps=2, rank=2, alpha=2), tmp_path / "out",
          0, False)
    A.fit(A.load_models(str(bases / "text2img")), "text2img", pairs, cfg(steps=2, rank=2, alpha=2), tmp_path / "new",
          0, False)
    from safetensors.torch import load_file

    a, b = load_file(tmp_path / "out" / A.ADAPTER_FILE), load_file(tmp_path / "new" / A.ADAPTER_FILE)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_training_masks_one_strategy_or_a_mixture():
    from panogenpp.masks import make_mask

    H, W = 48, 64
    one = A.training_masks("PRM", 3, H, W, np.random.default_rng(5))
    g = np.random.default_rng(5)  # a single strategy draws exactly what make_mask draws
    assert torch.equal(one, torch.from_numpy(np.stack([make_mask("PRM", H, W, g) for _ in range(3)]))[:, None])
    mix = A.training_masks(["PRM", "HIM"], 400, H, W, np.random.default_rng(1))[:, 0]
    prm = torch.from_numpy(make_mask("PRM", H, W, np.random.default_rng(0)))
    is_prm = torch.tensor([torch.equal(m, prm) for m in mix])
    halves = [torch.zeros(H, W) for _ in range(4)]
    for h, sl in zip(halves, [np.s_[:, :W // 2], np.s_[:, W // 2:], np.s_[:H // 2], np.s_[H // 2:]]):
        h[sl] = 1
    is_him = torch.tensor([any(torch.equal(m, h) for h in halves) for m in mix])
    assert bool((is_prm ^ is_him).all())  # every mask is one of the two kinds
    assert 160 < int(is_prm.sum()) < 240  # drawn half and half (binomial sd 10)
    assert int(is_him.sum()) == 400 - int(is_prm.sum())


def test_mask_strategy_list_is_validated(test_config):
    from panogenpp.config import check_config
    from panogenpp.errors import PanogenError

    conf = copy.deepcopy(test_config)
    conf["adapt"]["mask_strategy"] = ["PRM", "HIM"]
    check_config(conf)
    conf["adapt"]["mask_strategy"] = ["PRM", "XYZ"]
    with pytest.raises(PanogenError, match="adapt.mask_strategy"):
        check_config(conf)

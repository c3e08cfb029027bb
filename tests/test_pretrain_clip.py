"""The image encoder's pre-training tool (tools.pretrain_clip): its loss, augmentations, patch re-cut
and a resumable run on a micro config."""
import numpy as np
import pytest

from panogenpp.errors import PanogenError
from test_features import _views, clip_encoder, save_tiny_clip, tiny_clip  # noqa: F401  (tiny_clip: the shared fixture)


def test_training_captions_lose_their_colour_words_only():
    from tools.pretrain_clip import strip_colours

    assert (strip_colours("a photo of a purple sofa in a living room with dark grey walls and a blue tiled floor")
            == "a photo of a sofa in a living room with walls and a tiled floor")
    assert strip_colours("a photo of a kitchen with a stove") == "a photo of a kitchen with a stove"


def test_the_room_term_is_the_zero_shot_cross_entropy_at_the_room_each_caption_names(tiny_clip):
    """caption_rooms reads the one room a caption names ("a staircase" is the stairs; none or two: -1);
    clip_loss's room term is room_weight times the cross-entropy of ClipEncoder's zero-shot room logits
    (the first len(ROOM_TYPES) columns) at those rooms, over the captions that name one."""
    import torch
    import torch.nn.functional as F

    from panogenpp.world.layout import ROOM_TYPES
    from tools.pretrain_clip import caption_rooms, clip_loss, room_prompts

    caps = ["a photo of a stove in a kitchen", "a photo of a corner of a staircase", "a photo of a bedroom",
            "a photo of a corner", "a photo of a bathroom door in a hallway", "a photo of a dining room"]
    rooms = caption_rooms(caps)
    assert rooms.tolist() == [1, 8, 2, -1, -1, 4]
    enc = clip_encoder(str(tiny_clip / "clip"), logits="zero_shot")
    views = _views(3, 32, 32)[:6]
    px = enc.processor(images=list(views), return_tensors="pt")["pixel_values"]
    tok = enc._tokenizer()(caps, padding=True, truncation=True, return_tensors="pt")
    assert room_prompts()[:2] == ["a photo of a living room", "a photo of a kitchen"] and len(room_prompts()) == 9
    prompts = enc._tokenizer()(room_prompts(), padding=True, return_tensors="pt")
    args = (enc.model, px, tok.input_ids, tok.attention_mask, torch.from_numpy(rooms),
            (prompts.input_ids, prompts.attention_mask))
    with torch.no_grad():
        base = float(clip_loss(*args[:4]))
        assert float(clip_loss(*args, room_weight=0.0)) == base
        assert float(clip_loss(*args[:4], torch.full((6,), -1), args[5], room_weight=2.0)) == pytest.approx(base)
        logits = torch.from_numpy(enc.encode(views)[:, enc.feature_dim:enc.feature_dim + len(ROOM_TYPES)])
        keep = rooms >= 0
        ce = float(F.cross_entropy(logits[keep], torch.from_numpy(rooms[keep])))
        assert float(clip_loss(*args, room_weight=1.0)) - base == pytest.approx(ce, rel=1e-4)
        assert float(clip_loss(*args, room_weight=2.5)) - base == pytest.approx(2.5 * ce, rel=1e-4)


def test_encoder_pretraining_writes_a_loadable_folder_and_resumes(tmp_path):
    """python -m tools.pretrain_clip on a micro config: the folder ClipEncoder loads, its
    metrics, and a rerun that resumes the finished run (same bytes) instead of training again."""
    import json
    from pathlib import Path

    import yaml

    from tools import pretrain_clip as pretrain

    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "tools" / "configs" / "pretrain_clip.yaml").read_text())
    cfg.update(threads=1, work_dir=str(tmp_path / "work"))
    cfg["model"]["init_from"] = None  # a new model (the committed config fine-tunes the one before it)
    c = cfg["corpus"]
    c.update(cache_dir=str(tmp_path / "corpus"), width=32, height=24, supersample=1, workers=1)
    c["generic"].update(n_images=16, views_per_house=4)
    c["heldout"].update(n_images=4, views_per_house=2)
    cfg["model"].update(image_size=24, patch_size=8, projection_dim=8, vocab_size=300, max_length=16)
    cfg["model"]["vision"].update(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2)
    cfg["model"]["text"].update(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2)
    cfg["train"].update(max_steps=3, warmup_steps=1, batch_size=8, room_weight=0.5)
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    args = ["--config", str(tmp_path / "cfg.yaml"), "--out", str(tmp_path / "out")]
    assert pretrain.main(args) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["train"]["steps"] == 3 and m["corpus"]["generic_images"] == 16 and m["heldout_distinct_captions"] >= 1
    enc = clip_encoder(str(tmp_path / "out"), logits="zero_shot")
    rows = enc.encode(_views(0, 24, 32)[:4])
    assert rows.shape == (4, 8 + enc.logits_dim) and np.isfinite(rows).all()
    weights = (tmp_path / "out" / "model.safetensors").read_bytes()
    assert pretrain.main(args) == 0  # done earlier: the same weights, nothing trained
    assert (tmp_path / "out" / "model.safetensors").read_bytes() == weights
    cfg["train"]["lr"] = 5e-4  # another run's checkpoint is not resumed
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(PanogenError, match="phase.lr"):
        pretrain.main(args)

    # a fine-tune of that folder at patch 4: its tokenizer, the other settings checked against the folder
    cfg["train"]["lr"] = 1e-3
    cfg["model"].update(init_from=str(tmp_path / "out"), patch_size=4)
    cfg["work_dir"] = str(tmp_path / "work4")
    (tmp_path / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    assert pretrain.main(["--config", str(tmp_path / "cfg4.yaml"), "--out", str(tmp_path / "out4")]) == 0
    enc4 = clip_encoder(str(tmp_path / "out4"), logits="zero_shot")
    assert enc4.model.config.vision_config.patch_size == 4 and enc4.encode(_views(0, 24, 32)[:4]).shape == rows.shape
    assert (tmp_path / "out4" / "tokenizer.json").read_bytes() == (tmp_path / "out" / "tokenizer.json").read_bytes()
    assert json.loads((tmp_path / "out4" / "metrics.json").read_text())["train"]["steps"] == 3
    cfg["model"]["init_from"] = str(tmp_path / "nowhere")
    (tmp_path / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(PanogenError, match="init_from .*nowhere is not a model folder"):
        pretrain.main(["--config", str(tmp_path / "cfg4.yaml"), "--out", str(tmp_path / "out5")])
    cfg["model"]["init_from"] = str(tmp_path / "out")
    cfg["model"]["vision"]["hidden_size"] = 32
    (tmp_path / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(PanogenError, match=r"model.vision.hidden_size: 32 \(the folder's: 16\)"):
        pretrain.main(["--config", str(tmp_path / "cfg4.yaml"), "--out", str(tmp_path / "out5")])


def test_re_cut_patches_embed_a_shrunk_patch_as_the_old_patch(tmp_path):
    """resize_patches (FlexiViT's PI-resize), patch 8 -> 4 on a 32-px input: for a patch x in the range of
    the shrinking map's adjoint (x = B^T z), the new kernel on the shrunk patch B x gives exactly the old
    kernel's embedding of x; the position grid goes from 4x4 to 8x8 with the class position kept, a
    constant grid stays constant, and every other weight is the old model's."""
    import torch
    import torch.nn.functional as F
    from transformers import CLIPModel

    from tools.pretrain_clip import resize_patches

    old = CLIPModel.from_pretrained(save_tiny_clip(tmp_path / "c"))
    emb = old.vision_model.embeddings
    with torch.no_grad():
        emb.position_embedding.weight[1:] = emb.position_embedding.weight[1]  # one value per channel
    new = resize_patches(old, 4)
    assert new.config.vision_config.patch_size == 4 and old.config.vision_config.patch_size == 8

    def shrink(v):
        return F.interpolate(v, size=(4, 4), mode="bilinear", antialias=True, align_corners=False)

    z = torch.randn(5, 3, 4, 4, dtype=torch.float64)
    v = torch.zeros(5, 3, 8, 8, dtype=torch.float64, requires_grad=True)
    (x,) = torch.autograd.grad((shrink(v) * z).sum(), v)  # x = B^T z, the adjoint of shrinking
    w_old = emb.patch_embedding.weight.double()
    w_new = new.vision_model.embeddings.patch_embedding.weight.double()
    e_old = F.conv2d(x, w_old, stride=8).flatten(1)
    e_new = F.conv2d(shrink(x), w_new, stride=4).flatten(1)
    assert torch.allclose(e_new, e_old, atol=1e-4 * e_old.abs().max().item()), (e_new - e_old).abs().max()
    r = torch.randn(5, 3, 8, 8, dtype=torch.float64)  # a generic patch is only approximately kept
    assert not torch.allclose(F.conv2d(shrink(r), w_new, stride=4), F.conv2d(r, w_old, stride=8), atol=1e-4)

    pos_old, pos_new = emb.position_embedding.weight, new.vision_model.embeddings.position_embedding.weight
    assert pos_new.shape == (1 + 8 * 8, pos_old.shape[1])
    assert torch.equal(pos_new[0], pos_old[0]) and torch.allclose(pos_new[1:], pos_old[1].expand(64, -1), atol=1e-6)
    sd_old, sd_new = old.state_dict(), new.state_dict()
    same = [k for k in sd_old if "patch_embedding" not in k and "position_" not in k]
    assert len(same) > 20 and all(torch.equal(sd_old[k], sd_new[k]) for k in same)

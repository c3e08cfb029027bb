"""Feature files in DUET's HDF5 layout and the CLIP encoder path (tiny offline models)."""
import h5py
import numpy as np
import pytest

from panogenpp.errors import PanogenError
from panogenpp.features import FeatureReader, merge_shards, write_shard


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory):
    import torch
    from transformers import (CLIPConfig, CLIPImageProcessorPil, CLIPModel, ViTConfig, ViTForImageClassification,
                              ViTImageProcessorPil)

    out = tmp_path_factory.mktemp("clip")
    torch.manual_seed(0)
    cfg = CLIPConfig(text_config={"hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1,
                                  "num_attention_heads": 2, "vocab_size": 64},
                     vision_config={"hidden_size": 24, "intermediate_size": 48, "num_hidden_layers": 1,
                                    "num_attention_heads": 2, "image_size": 32, "patch_size": 8},
                     projection_dim=12)
    CLIPModel(cfg).save_pretrained(out / "clip")
    CLIPImageProcessorPil(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}).save_pretrained(out / "clip")
    vit = ViTForImageClassification(ViTConfig(hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                                              num_attention_heads=2, image_size=32, patch_size=8, num_labels=1000))
    vit.save_pretrained(out / "vit")
    ViTImageProcessorPil(size={"height": 32, "width": 32}).save_pretrained(out / "vit")
    return out


def _views(seed):
    return np.random.default_rng(seed).integers(0, 255, (36, 48, 64, 3)).astype(np.uint8)


def test_clip_encoder_dims_and_determinism(tiny_clip):
    from panogenpp.features.encoders import ClipEncoder

    enc = ClipEncoder(str(tiny_clip / "clip"), batch_size=7)
    f = enc.encode(_views(0))
    assert f.shape == (36, 12) and f.dtype == np.float32 and enc.dim == 12
    assert np.array_equal(f, ClipEncoder(str(tiny_clip / "clip"), batch_size=7).encode(_views(0)))  # same bytes
    assert np.allclose(f, ClipEncoder(str(tiny_clip / "clip"), batch_size=36).encode(_views(0)), atol=1e-5)
    pre = ClipEncoder(str(tiny_clip / "clip"), pre_projection=True, logits_model=str(tiny_clip / "vit"))
    g = pre.encode(_views(0))
    assert g.shape == (36, 24 + 1000) and pre.dim == 1024


def test_missing_model_is_one_clear_error(tmp_path):
    from panogenpp.features.encoders import ClipEncoder

    with pytest.raises(PanogenError, match="cannot load"):
        ClipEncoder(str(tmp_path / "nothing"))


def test_hdf5_layout_reads_back_as_duet_expects(tiny_clip, tmp_path):
    from panogenpp.features.encoders import ClipEncoder

    enc = ClipEncoder(str(tiny_clip / "clip"))
    views = {("scanA", "vp1"): _views(1), ("scanA", "vp2"): _views(2), ("scanB", "vp3"): _views(3)}
    feats = {k: enc.encode(v) for k, v in views.items()}
    write_shard(tmp_path / "a.h5", [(s, v, feats[(s, v)]) for s, v in feats if s == "scanA"], 640, 480, 60)
    write_shard(tmp_path / "b.h5", [(s, v, feats[(s, v)]) for s, v in feats if s == "scanB"], 640, 480, 60)
    assert merge_shards([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "all.hdf5") == 3
    with h5py.File(tmp_path / "all.hdf5", "r") as f:
        assert sorted(f.keys()) == ["scanA_vp1", "scanA_vp2", "scanB_vp3"]
        ds = f["scanA_vp2"]
        assert ds.shape == (36, 12) and ds.dtype == np.float32
        assert dict(ds.attrs) == {"scanId": "scanA", "viewpointId": "vp2", "image_w": 640, "image_h": 480, "vfov": 60.0}
    r = FeatureReader(tmp_path / "all.hdf5")
    for (s, v), x in feats.items():
        got = r.get(s, v)
        assert np.array_equal(got, x)
        # row i is view i: the row of view 5 is the encoding of view 5 alone
        assert np.allclose(got[5], enc.encode(views[(s, v)][5:6])[0], atol=1e-5)
    assert r.dim == 12 and "scanB_vp3" in r
    with pytest.raises(PanogenError, match="scanB_nope"):
        r.get("scanB", "nope")


def test_shards_reject_bad_shapes_and_duplicate_keys(tmp_path):
    with pytest.raises(PanogenError, match="expected"):
        write_shard(tmp_path / "x.h5", [("s", "v", np.zeros((35, 4)))], 1, 1, 60)
    write_shard(tmp_path / "a.h5", [("s", "v", np.zeros((36, 4)))], 1, 1, 60)
    write_shard(tmp_path / "b.h5", [("s", "v", np.ones((36, 4)))], 1, 1, 60)
    with pytest.raises(PanogenError, match="already"):
        merge_shards([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "m.hdf5")
    assert not (tmp_path / "m.hdf5").exists()

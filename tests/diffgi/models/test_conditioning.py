"""Conditioning: label vocabulary, time embedding, pattern maps and their pyramid, and DINOv2 from a local folder."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from diffgi.models.conditioning import (
    CONDITION_CHANNELS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    LabelVocabulary,
    OccupancyEncoder,
    check_timesteps,
    pattern_condition,
    timestep_embedding,
)

TINY_DINO = {
    "hidden_size": 32,
    "num_hidden_layers": 1,
    "num_attention_heads": 2,
    "mlp_ratio": 2,
    "image_size": 28,
    "patch_size": 14,
}


def test_label_vocabulary_round_trip_and_null():
    vocab = LabelVocabulary(["tee", "dress", "skirt"])
    assert len(vocab) == vocab.num_classes == 3 and vocab.null_index == 3
    idx = vocab.encode(["skirt", None, "tee"])
    assert idx.dtype == torch.int64 and idx.tolist() == [2, 3, 0]
    assert vocab.decode(idx) == ["skirt", None, "tee"]
    assert vocab.index("dress") == 1 and vocab.name(1) == "dress"
    with pytest.raises(ValueError, match="unknown label 'shirt'; known labels: tee, dress, skirt"):
        vocab.index("shirt")
    with pytest.raises(ValueError, match="null class"):
        vocab.name(3)
    with pytest.raises(ValueError, match="out of range"):
        vocab.name(7)
    with pytest.raises(ValueError, match="repeated: tee"):
        LabelVocabulary(["tee", "tee"])
    with pytest.raises(ValueError, match="at least one"):
        LabelVocabulary([])


def test_timestep_embedding():
    t = torch.tensor([0.0, 0.5, 1.0])
    emb = timestep_embedding(t, 8)
    assert emb.shape == (3, 8)
    assert torch.equal(emb[0], torch.tensor([1.0, 1, 1, 1, 0, 0, 0, 0]))  # cos(0), sin(0)
    # the first frequency is 1: cos(1000 t), sin(1000 t)
    assert torch.allclose(emb[1, [0, 4]], torch.tensor([np.cos(500.0), np.sin(500.0)], dtype=torch.float32))
    assert timestep_embedding(t, 7).shape == (3, 7)
    assert check_timesteps(torch.tensor(0.25), 4).tolist() == [0.25] * 4
    with pytest.raises(ValueError, match="float tensor"):
        check_timesteps(torch.tensor([1, 2]), 2)


def test_occupancy_pyramid_sides():
    enc = OccupancyEncoder((4, 6, 8, 10))
    feats = enc(torch.rand(2, 1, 256, 256))
    assert [tuple(f.shape) for f in feats] == [(2, 4, 32, 32), (2, 6, 16, 16), (2, 8, 8, 8), (2, 10, 4, 4)]
    assert [tuple(f.shape[2:]) for f in OccupancyEncoder((4, 4), in_size=32)(torch.rand(1, 1, 32, 32))] == [
        (32, 32),
        (16, 16),
    ]
    with pytest.raises(ValueError, match="power-of-two"):
        OccupancyEncoder((4, 4), in_size=96)


@pytest.fixture(scope="module")
def dino_folder(tmp_path_factory):
    pytest.importorskip("transformers")
    from diffgi.models.conditioning import DinoEncoder

    torch.manual_seed(0)
    enc = DinoEncoder.from_config(TINY_DINO)
    folder = tmp_path_factory.mktemp("dino")
    enc.model.save_pretrained(folder)  # the layout of a local facebook/dinov2-large download
    return folder, enc


def test_dino_from_a_local_folder(dino_folder):
    from diffgi.models.conditioning import DinoEncoder

    folder, enc = dino_folder
    back = DinoEncoder.from_pretrained(folder)
    images = torch.randint(0, 256, (2, 40, 50, 3), dtype=torch.uint8)  # any size: resized to 28
    tokens = back.encode(images)
    assert tokens.shape == (2, back.num_tokens, 32) == (2, 1 + 2 * 2, 32) and back.hidden_size == 32
    assert torch.equal(tokens, enc.encode(images))  # the weights came back exactly
    assert not any(p.requires_grad for p in back.parameters()) and not tokens.requires_grad
    back.train()
    assert not back.training  # frozen: stays in eval mode
    wide = DinoEncoder.from_pretrained(folder, image_size=42)
    assert wide.encode(images).shape == (2, 1 + 3 * 3, 32) and wide.num_tokens == 10


def test_dino_tokens_drive_the_image_dit(dino_folder):
    from diffgi.models.dit import DIT_PRESETS, ImageDiT

    _, enc = dino_folder
    dit = DIT_PRESETS["DiT-Tiny"](ImageDiT, cond_dim=enc.hidden_size, input_size=8)
    tokens = enc.encode(torch.rand(1, 3, 28, 28))
    assert dit(torch.randn(1, 4, 8, 8), torch.rand(1), tokens=tokens).shape == (1, 4, 8, 8)


def test_preprocess_normalises_with_imagenet_statistics(dino_folder):
    _, enc = dino_folder
    mean, std = torch.tensor(IMAGENET_MEAN), torch.tensor(IMAGENET_STD)
    flat = mean.view(1, 3, 1, 1).expand(1, 3, 64, 64).clone()  # a float image of the mean colour
    assert torch.allclose(enc.preprocess(flat), torch.zeros(1, 3, 28, 28), atol=1e-5)
    white = np.full((1, 28, 28, 3), 255, dtype=np.uint8)
    out = enc.preprocess(white)
    assert out.shape == (1, 3, 28, 28)
    assert torch.allclose(out[0, :, 5, 5], (1 - mean) / std, atol=1e-6)


def test_preprocess_and_loading_reject_bad_input(dino_folder, tmp_path):
    from diffgi.models.conditioning import DinoEncoder

    _, enc = dino_folder
    with pytest.raises(ValueError, match=r"uint8 images must be \(B, H, W, 3\)"):
        enc.preprocess(torch.zeros(1, 3, 28, 28, dtype=torch.uint8))
    with pytest.raises(ValueError, match=r"uint8 images must be \(B, H, W, 3\)"):
        enc.preprocess(torch.zeros(1, 28, 28, 4, dtype=torch.uint8))  # RGBA
    with pytest.raises(ValueError, match=r"float images must be \(B, 3, H, W\)"):
        enc.preprocess(torch.zeros(1, 28, 28, 3))
    with pytest.raises(ValueError, match=r"n \* 0.5 \+ 0.5"):
        enc.preprocess(torch.full((1, 3, 28, 28), -0.5))  # raw normals in [-1, 1]
    with pytest.raises(ValueError, match="dtype torch.int32"):
        enc.preprocess(torch.zeros(1, 28, 28, 3, dtype=torch.int32))
    with pytest.raises(ValueError, match="multiple of the patch"):
        DinoEncoder.from_config(TINY_DINO, image_size=30)
    with pytest.raises(FileNotFoundError, match="no config.json"):
        DinoEncoder.from_pretrained(tmp_path / "nowhere")
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "dinov2", **TINY_DINO}))
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        DinoEncoder.from_pretrained(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "vit"}))
    with pytest.raises(ValueError, match="not a DINOv2"):
        DinoEncoder.from_pretrained(tmp_path)


def test_pattern_condition_modes():
    tsdf = torch.linspace(-1, 1, 16).view(1, 1, 4, 4)
    assert torch.equal(pattern_condition(tsdf, "tsdf"), tsdf)
    assert torch.equal(pattern_condition(tsdf, "occupancy"), torch.where(tsdf > 0, 1.0, -1.0))
    place = torch.full((1, 3, 4, 4), 2.0)  # outside the frame: clipped
    both = pattern_condition(tsdf, "tsdf+placement", place)
    assert both.shape == (1, CONDITION_CHANNELS["tsdf+placement"], 4, 4)
    assert torch.equal(both[:, :1], tsdf)
    inside = (tsdf > 0).expand(-1, 3, -1, -1)
    assert torch.all(both[:, 1:][inside] == 1.0) and torch.all(both[:, 1:][~inside] == 0.0)
    with pytest.raises(ValueError, match="needs the panels' placement map"):
        pattern_condition(tsdf, "tsdf+placement")
    with pytest.raises(ValueError, match=r"must be \(1, 3, 4, 4\)"):
        pattern_condition(tsdf, "tsdf+placement", place[:, :2])
    with pytest.raises(ValueError, match="choose tsdf, occupancy, tsdf\\+placement"):
        pattern_condition(tsdf, "mask")


def test_occupancy_encoder_takes_more_channels():
    feats = OccupancyEncoder((4, 6), in_size=64, latent_size=16, in_channels=4)(torch.rand(2, 4, 64, 64))
    assert [tuple(f.shape) for f in feats] == [(2, 4, 16, 16), (2, 6, 8, 8)]

"""The image DiT's own encoder: tokens of front views, in the DiT's forward, trained through it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from diffgi.models.dit import ImageDiT
from diffgi.models.image_encoder import ConvImageEncoder, images_to_unit

TINY = {"image_size": 32, "widths": [4, 8, 8, 16]}


def _dit(**kw):
    torch.manual_seed(0)
    net = ImageDiT(cond_dim=16, input_size=8, patch_size=2, hidden_size=32, depth=1, num_heads=2, encoder=TINY, **kw)
    with torch.no_grad():  # AdaLN-Zero and the zero final layer would hide the condition
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    return net.eval()


def test_tokens_of_front_views():
    enc = ConvImageEncoder(**TINY)
    assert (enc.hidden_size, enc.num_tokens) == (16, 4)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    a = enc.encode(image)
    assert a.shape == (2, 4, 16) and torch.isfinite(a).all()
    unit = torch.from_numpy(image).permute(0, 3, 1, 2).float() / 255.0
    assert torch.allclose(enc.encode(unit), a)  # uint8 (B, H, W, 3) and float (B, 3, H, W) alike
    big = np.repeat(np.repeat(image, 2, axis=1), 2, axis=2)  # 64 px, resized to 32 (antialiased)
    assert images_to_unit(big, 32).shape == (2, 3, 32, 32) and enc.encode(big).shape == (2, 4, 16)
    flat = np.full((1, 64, 48, 3), 77, np.uint8)  # resizing keeps a flat image flat
    assert torch.allclose(images_to_unit(flat, 32), torch.full((1, 3, 32, 32), 77 / 255.0), atol=1e-6)
    assert not torch.allclose(enc.encode(255 - image), a)


def test_bad_images_and_sizes():
    with pytest.raises(ValueError, match="multiple of 16"):
        ConvImageEncoder(image_size=40)
    with pytest.raises(ValueError, match="four positive"):
        ConvImageEncoder(widths=(8, 8))
    with pytest.raises(ValueError, match=r"\(B, H, W, 3\) RGB"):
        images_to_unit(np.zeros((1, 8, 8, 4), np.uint8), 32)
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        images_to_unit(torch.full((1, 3, 8, 8), 2.0), 32)
    with pytest.raises(ValueError, match="dtype"):
        images_to_unit(torch.zeros((1, 3, 8, 8), dtype=torch.int32), 32)
    with pytest.raises(ValueError, match="empty"):
        images_to_unit(np.zeros((0, 8, 8, 3), np.uint8), 32)
    with pytest.raises(ValueError, match="cond_dim"):
        ImageDiT(cond_dim=32, input_size=8, hidden_size=32, depth=1, num_heads=2, encoder=TINY)


def test_images_in_the_forward_are_their_tokens():
    net = _dit()
    x, t = torch.randn(2, 4, 8, 8), torch.full((2,), 0.3)
    images = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        tokens = net.encode_images(images)
        v = net(x, t, images=images)
        assert torch.allclose(v, net(x, t, tokens=tokens))
        keep = torch.tensor([True, False])
        dropped = net(x, t, images=images, keep=keep)
        null = net(x, t, tokens=ImageDiT.null_tokens(tokens))
        assert torch.allclose(dropped[0], v[0]) and torch.allclose(dropped[1], null[1])  # guidance dropout
    with pytest.raises(ValueError, match="either tokens or images"):
        net(x, t)
    with pytest.raises(ValueError, match="either tokens or images"):
        net(x, t, tokens=tokens, images=images)
    with pytest.raises(ValueError, match=r"keep must be \(2,\)"):
        net(x, t, images=images, keep=torch.ones(3, dtype=torch.bool))
    plain = ImageDiT(cond_dim=16, input_size=8, hidden_size=32, depth=1, num_heads=2)
    with pytest.raises(ValueError, match="no image encoder of its own"):
        plain.encode_images(images)


def test_the_flow_loss_trains_the_encoder(tmp_path):
    net = _dit().train()
    images = torch.rand(2, 3, 32, 32)
    loss = net(torch.randn(2, 4, 8, 8), torch.full((2,), 0.5), images=images).square().mean()
    loss.backward()
    first = net.encoder.stages[0].weight.grad
    assert first is not None and float(first.abs().sum()) > 0
    net.save_pretrained(tmp_path / "g", dtype=torch.float16)
    back = ImageDiT.from_pretrained(tmp_path / "g").eval()
    assert back.config["encoder"] == {"image_size": 32, "widths": [4, 8, 8, 16]}
    with torch.no_grad():
        a, b = net.eval().encode_images(images), back.encode_images(images)
    assert torch.allclose(a, b, atol=5e-2) and back.encoder.pos.dtype == torch.float32
    assert ImageDiT.keep_mask(1000, 0.1, "cpu", torch.Generator().manual_seed(0)).float().mean().item() == \
        pytest.approx(0.9, abs=0.03)

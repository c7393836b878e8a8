"""What the image encoder trains on: normal maps, and photo-like renders made from them."""

from __future__ import annotations

import pytest
import torch

from training.common.image_augment import augment, photo_like, random_looks


def _normal_map() -> torch.Tensor:
    """(1, 3, 4, 4) uint8: a facing pixel (+Z), a pixel facing right (+X), the rest background."""
    img = torch.zeros(1, 3, 4, 4, dtype=torch.uint8)
    img[0, :, 0, 0] = torch.tensor([128, 128, 255], dtype=torch.uint8)
    img[0, :, 0, 1] = torch.tensor([255, 128, 128], dtype=torch.uint8)
    return img


def test_a_photo_like_render_shades_the_cloth_and_fills_the_backdrop():
    out = photo_like(_normal_map(), torch.tensor([[0.8, 0.4, 0.2]]), torch.tensor([[0.0, 0.0, 1.0]]),
                     torch.tensor([0.9]), ambient=0.2)
    assert torch.allclose(out[0, :, 0, 0], torch.tensor([0.8, 0.4, 0.2]), atol=1e-2)  # lit head-on
    assert torch.allclose(out[0, :, 0, 1], 0.2 * torch.tensor([0.8, 0.4, 0.2]), atol=1e-2)  # ambient only
    assert torch.allclose(out[0, :, 1:, :], torch.full((3, 3, 4), 0.9))  # the backdrop
    with pytest.raises(ValueError, match="uint8"):
        photo_like(_normal_map().float(), torch.ones(1, 3), torch.ones(1, 3), torch.ones(1))
    with pytest.raises(ValueError, match=r"\(1, 3\)"):
        photo_like(_normal_map(), torch.ones(2, 3), torch.ones(1, 3), torch.ones(1))


def test_augment_is_seeded_and_mixes_both_kinds():
    images = _normal_map().repeat(64, 1, 1, 1)
    a = augment(images, torch.Generator().manual_seed(3))
    assert torch.equal(a, augment(images, torch.Generator().manual_seed(3)))
    plain = images.float() / 255.0
    same = (a == plain).flatten(1).all(dim=1)
    assert 10 < int(same.sum()) < 54  # about half stay normal maps
    assert torch.equal(augment(images, torch.Generator().manual_seed(3), photo=0.0), plain)
    assert not (augment(images, torch.Generator().manual_seed(3), photo=1.0) == plain).flatten(1).all(dim=1).any()
    colour, light, backdrop = random_looks(100, torch.Generator().manual_seed(0))
    assert colour.min() >= 0.2 and colour.max() <= 0.9 and (light[:, 2] == 1).all() and backdrop.min() >= 0.55
    with pytest.raises(ValueError, match="photo-like share"):
        augment(images, torch.Generator(), photo=1.5)

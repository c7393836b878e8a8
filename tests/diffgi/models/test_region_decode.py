"""A window of a latent decoded with a whole decode's GroupNorm statistics."""

from __future__ import annotations

import pytest
import torch

from diffgi.models.region_decode import decode_recording, decode_region, merge_boxes
from diffgi.models.vae import DiffGIVAE


@pytest.fixture(scope="module")
def ae():
    torch.manual_seed(0)
    vae = DiffGIVAE("tiny").eval()
    vae.ae.use_subpixel_upsampling()
    return vae.ae


@pytest.fixture(scope="module")
def z():
    return torch.randn(1, 4, 16, 16, generator=torch.Generator().manual_seed(1))


def test_the_recording_decode_is_the_decode(ae, z):
    with torch.no_grad():
        want = ae.decode(z).sample
    got, stats = decode_recording(ae, z)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=0)
    assert set(stats.sum) == set(stats.sq) == set(stats.count) and {"out", "up0.res0.norm1"} <= set(stats.sum)
    assert stats.sum["out"].shape[-2:] == (16, 16)


def test_a_window_wide_enough_is_the_whole_decode_there(ae, z):
    whole, stats = decode_recording(ae, z)
    [(got, (r0, c0))] = decode_region(ae, z, [((0, 16), (0, 16))], stats)
    assert (r0, c0) == (0, 0)
    torch.testing.assert_close(got, whole, atol=1e-5, rtol=0)
    # an inner window: with a halo as wide as the upsampling path sees (about 8.5 cells) its cells are exact
    [(got, (r0, c0))] = decode_region(ae, z, [((5, 9), (6, 11))], stats, halo=9)
    inner = got[:, :, (5 - r0) * 8:(9 - r0) * 8, (6 - c0) * 8:(11 - c0) * 8]
    torch.testing.assert_close(inner, whole[:, :, 40:72, 48:88], atol=1e-5, rtol=0)
    # without a halo the window's own edges are wrong: zeros stand in for the cells beyond them
    [(got, (r0, c0))] = decode_region(ae, z, [((5, 9), (6, 11))], stats, halo=0)
    assert (r0, c0) == (5, 6) and got.shape[-2:] == (32, 40)
    assert (got - whole[:, :, 40:72, 48:88]).abs().max() > 1e-3


def test_another_latent_in_the_window_is_its_decode_there(ae, z):
    """Cells changed inside the window: the window decodes the changed latent, with the old statistics."""
    _, stats = decode_recording(ae, z)
    edited = z.clone()
    edited[:, :, 6:8, 7:10] += 1.0
    want, _ = decode_recording(ae, edited)
    [(got, (r0, c0))] = decode_region(ae, edited, [((6, 8), (7, 10))], stats, halo=9)
    inner = got[:, :, (6 - r0) * 8:(8 - r0) * 8, (7 - c0) * 8:(10 - c0) * 8]
    before, _ = decode_recording(ae, z)
    moved = (want - before)[:, :, 48:64, 56:80].abs().mean()
    # the window shows the edit: nearer its whole decode than the decode before it (in this tiny random decoder the
    # middle block's attention spreads the edit over every cell, which a window cannot see)
    assert (inner - want[:, :, 48:64, 56:80]).abs().mean() < 0.5 * moved


def test_bad_windows_are_refused(ae, z):
    _, stats = decode_recording(ae, z)
    for rows, cols, halo in (((3, 3), (0, 4), 1), ((0, 17), (0, 4), 1), ((0, 4), (-1, 4), 1), ((0, 4), (0, 4), -1)):
        with pytest.raises(ValueError, match="not inside"):
            decode_region(ae, z, [(rows, cols)], stats, halo)
    with pytest.raises(ValueError, match="another latent size"):
        decode_region(ae, z[:, :, :8, :8], [((0, 4), (0, 4))], stats)
    with pytest.raises(ValueError, match="no window"):
        decode_region(ae, z, [], stats)
    with pytest.raises(ValueError, match="overlap"):
        decode_region(ae, z, [((0, 2), (0, 2)), ((4, 6), (0, 2))], stats, halo=2)


def test_two_windows_in_step_are_each_the_whole_decode_there(ae):
    """Two places decoded as two windows in step, each with a halo as wide as the decoder sees: each window's cells
    are the whole decode's."""
    z = torch.randn(1, 4, 32, 32, generator=torch.Generator().manual_seed(2))
    whole, stats = decode_recording(ae, z)
    boxes = [((1, 3), (1, 3)), ((27, 30), (26, 29))]
    assert merge_boxes(boxes, 9, (32, 32)) == boxes
    assert merge_boxes(boxes, 13, (32, 32)) == [((1, 30), (1, 29))]  # grown by 13 they meet: one box
    parts = decode_region(ae, z, boxes, stats, halo=9)
    for ((a, b), (c, e)), (x, (r0, c0)) in zip(boxes, parts, strict=True):
        assert (r0, c0) == (max(a - 9, 0), max(c - 9, 0))
        inner = x[:, :, (a - r0) * 8:(b - r0) * 8, (c - c0) * 8:(e - c0) * 8]
        torch.testing.assert_close(inner, whole[:, :, a * 8:b * 8, c * 8:e * 8], atol=1e-5, rtol=0)

"""A window of a latent decoded with a whole decode's GroupNorm statistics."""

from __future__ import annotations

import pytest
import torch

from diffgi.models.region_decode import decode_recording, decode_region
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
    got, (r0, c0) = decode_region(ae, z, (0, 16), (0, 16), stats)
    assert (r0, c0) == (0, 0)
    torch.testing.assert_close(got, whole, atol=1e-5, rtol=0)
    # an inner window: with a halo as wide as the upsampling path sees (about 8.5 cells) its cells are exact
    got, (r0, c0) = decode_region(ae, z, (5, 9), (6, 11), stats, halo=9)
    inner = got[:, :, (5 - r0) * 8:(9 - r0) * 8, (6 - c0) * 8:(11 - c0) * 8]
    torch.testing.assert_close(inner, whole[:, :, 40:72, 48:88], atol=1e-5, rtol=0)
    # without a halo the window's own edges are wrong: zeros stand in for the cells beyond them
    got, (r0, c0) = decode_region(ae, z, (5, 9), (6, 11), stats, halo=0)
    assert (r0, c0) == (5, 6) and got.shape[-2:] == (32, 40)
    assert (got - whole[:, :, 40:72, 48:88]).abs().max() > 1e-3


def test_another_latent_in_the_window_is_its_decode_there(ae, z):
    """Cells changed inside the window: the window decodes the changed latent, with the old statistics."""
    _, stats = decode_recording(ae, z)
    edited = z.clone()
    edited[:, :, 6:8, 7:10] += 1.0
    want, _ = decode_recording(ae, edited)
    got, (r0, c0) = decode_region(ae, edited, (6, 8), (7, 10), stats, halo=9)
    inner = got[:, :, (6 - r0) * 8:(8 - r0) * 8, (7 - c0) * 8:(10 - c0) * 8]
    before, _ = decode_recording(ae, z)
    moved = (want - before)[:, :, 48:64, 56:80].abs().mean()
    # the window's statistics replace the recorded ones of its cells: the window's decode is the edit's, nearly
    assert (inner - want[:, :, 48:64, 56:80]).abs().mean() < 0.05 * moved


def test_bad_windows_are_refused(ae, z):
    _, stats = decode_recording(ae, z)
    for rows, cols, halo in (((3, 3), (0, 4), 1), ((0, 17), (0, 4), 1), ((0, 4), (-1, 4), 1), ((0, 4), (0, 4), -1)):
        with pytest.raises(ValueError, match="not inside"):
            decode_region(ae, z, rows, cols, stats, halo)
    with pytest.raises(ValueError, match="another latent size"):
        decode_region(ae, z[:, :, :8, :8], (0, 4), (0, 4), stats)

"""The KL autoencoder written out: diffusers' parameters in diffusers' order, the same outputs bit for bit, the
shipped weights decoding as they did, and no diffusers import on the way."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from diffgi.models.autoencoder import AutoencoderKL
from diffgi.models.vae import LAYOUTS, DiffGIVAE, _autoencoder_config
from diffgi.paths import resources_dir

diffusers = pytest.importorskip("diffusers")


def _pair(layout: str, seed: int = 0):
    cfg = _autoencoder_config(layout)
    torch.manual_seed(seed)
    theirs = diffusers.AutoencoderKL(**cfg).eval()
    for p in theirs.parameters():  # not diffusers' init only: every weight and bias matters
        p.data.add_(0.05 * torch.randn_like(p))
    mine = AutoencoderKL(**cfg).eval()
    mine.load_state_dict(theirs.state_dict(), strict=True)
    return theirs, mine


@pytest.mark.parametrize("layout", ["tiny", "small"])
def test_the_same_parameters_in_the_same_order(layout):
    """The order matters too: an optimizer's saved state is matched to parameters by position."""
    theirs, mine = _pair(layout)
    assert [(k, v.shape) for k, v in theirs.named_parameters()] == [(k, v.shape) for k, v in mine.named_parameters()]
    assert list(theirs.state_dict()) == list(mine.state_dict())


@pytest.mark.parametrize("layout", ["tiny", "small"])
def test_encode_decode_and_their_gradients_match_diffusers(layout):
    theirs, mine = _pair(layout, seed=1)
    x = torch.randn(2, 4, 64, 64)
    with torch.no_grad():
        pa, pb = theirs.encode(x).latent_dist, mine.encode(x).latent_dist
        assert torch.equal(pa.mean, pb.mean) and torch.equal(pa.logvar, pb.logvar) and torch.equal(pa.kl(), pb.kl())
        assert torch.equal(theirs.decode(pa.mode()).sample, mine.decode(pb.mode()).sample)
        g = torch.Generator().manual_seed(3)
        draw = pb.sample(torch.Generator().manual_seed(3))
        assert torch.equal(pa.sample(g), draw) and draw.shape == (2, 4, 8, 8)
    for model in (theirs, mine):
        model.zero_grad()
        out = model.decode(model.encode(x).latent_dist.mode()).sample
        (out.square().mean() + model.encode(x).latent_dist.kl().mean()).backward()
    for (name, a), b in zip(theirs.named_parameters(), mine.parameters(), strict=True):
        assert torch.allclose(a.grad, b.grad, rtol=1e-5, atol=1e-7), name


@pytest.mark.parametrize("layout", ["tiny", "small"])
def test_subpixel_upsampling_decodes_the_same_and_follows_the_weights(layout):
    theirs, mine = _pair(layout, seed=2)
    z = torch.randn(2, 4, 16, 16)
    with torch.no_grad():
        want = theirs.decode(z).sample
        mine.use_subpixel_upsampling()
        got = mine.decode(z).sample
        assert not torch.equal(got, want) and torch.allclose(got, want, atol=2e-5, rtol=0)
        for p in mine.parameters():  # new weights (a training step): the phase kernels are remade
            p.add_(0.01)
        for p in theirs.parameters():
            p.add_(0.01)
        assert torch.allclose(mine.decode(z).sample, theirs.decode(z).sample, atol=2e-5, rtol=0)
    out = mine.decode(z.requires_grad_()).sample  # with gradients: the plain upsampling, as diffusers
    assert torch.equal(out.detach(), theirs.decode(z.detach()).sample)
    mine.use_subpixel_upsampling(False)
    with torch.no_grad():
        assert torch.equal(mine.decode(z).sample, theirs.decode(z).sample)


def test_the_shipped_vae_decodes_as_through_diffusers():
    folder = resources_dir() / "weights" / "vae"
    if not (folder / "model.safetensors").is_file():
        pytest.skip("no shipped VAE weights")
    vae = DiffGIVAE.from_pretrained(folder)
    theirs = diffusers.AutoencoderKL(**_autoencoder_config(vae.layout)).eval()
    theirs.load_state_dict(vae.ae.state_dict(), strict=True)
    z = torch.randn(1, 4, 32, 32, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert torch.equal(vae.eval().decode(z), theirs.decode(z).sample)


def test_a_drape_process_loads_the_vae_without_importing_diffusers():
    code = ("import sys, torch\nfrom diffgi.models.vae import DiffGIVAE\n"
            "vae = DiffGIVAE('tiny')\nvae.decode(torch.zeros(1, 4, 4, 4))\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('diffusers', 'transformers')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_a_config_it_does_not_implement_is_refused():
    with pytest.raises(ValueError, match="DownEncoderBlock2D"):
        AutoencoderKL(block_out_channels=[8, 16], down_block_types=["DownEncoderBlock2D", "AttnDownEncoderBlock2D"])
    with pytest.raises(ValueError, match="multiple of norm_num_groups"):
        AutoencoderKL(block_out_channels=[8, 12], norm_num_groups=8)
    assert set(LAYOUTS) >= {"tiny", "small", "sd15"}

"""The DiffGI-VAE: shapes, save/load, SD1.5 widening, and the normal loss's gradient path."""

from __future__ import annotations

import json

import pytest
import torch

pytest.importorskip("diffusers")

from diffgi.convert import mesh_to_gi  # noqa: E402
from diffgi.models.gi_tensor import from_tensor, to_tensor  # noqa: E402
from diffgi.models.vae import DiffGIVAE  # noqa: E402
from diffgi.models.vae_loss import normal_loss, position_loss, vae_loss  # noqa: E402


@pytest.fixture(scope="module")
def batch(skirt):
    gi = mesh_to_gi(skirt, resolution=64)
    return torch.stack([to_tensor(gi), to_tensor(gi)]), gi


def test_shapes_and_latent_size(batch):
    x, _ = batch
    vae = DiffGIVAE("tiny")
    post = vae.encode(x)
    assert post.mean.shape == (2, 4, 8, 8)  # 64 / 8: 256^2 gives 32 x 32 x 4
    assert vae.decode(post.mode()).shape == x.shape


def test_tensor_round_trip(batch):
    x, gi = batch
    back = from_tensor(x[0], gi)
    assert torch.allclose(torch.from_numpy(back.position), torch.from_numpy(gi.position), atol=1e-5)
    assert (back.chart == gi.chart).all()


def test_save_and_load_are_exact(tmp_path, batch):
    x, _ = batch
    vae = DiffGIVAE("tiny").eval()
    vae.save_pretrained(tmp_path / "vae")
    assert sorted(p.name for p in (tmp_path / "vae").iterdir()) == ["config.json", "model.safetensors"]
    back = DiffGIVAE.from_pretrained(tmp_path / "vae").eval()
    a, b = vae.state_dict(), back.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with torch.no_grad():
        assert torch.allclose(vae(x, sample=False)[0], back(x, sample=False)[0], atol=1e-6)
    with pytest.raises(ValueError, match="layout='tiny', but layout='small' was asked for"):
        DiffGIVAE.from_pretrained(tmp_path / "vae", layout="small")
    (tmp_path / "vae" / "config.json").write_text(json.dumps({"model": "DiffGIVAE", "layout": "small"}))
    with pytest.raises(ValueError, match="do not fit"):
        DiffGIVAE.from_pretrained(tmp_path / "vae")
    (tmp_path / "vae" / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        DiffGIVAE.from_pretrained(tmp_path / "vae")
    with pytest.raises(FileNotFoundError, match="no config.json"):
        DiffGIVAE.from_pretrained(tmp_path / "empty")


def test_sd15_weights_widen_with_zeros(tmp_path, monkeypatch):
    from diffusers import AutoencoderKL

    import diffgi.models.vae as V

    # a tiny stand-in for a local SD1.5 folder: same layout name, RGB in/out
    monkeypatch.setitem(V.LAYOUTS, "sd15", V.LAYOUTS["tiny"])
    rgb = AutoencoderKL(**V._autoencoder_config("sd15", in_channels=3))
    rgb.save_pretrained(tmp_path / "sd15", safe_serialization=True)
    vae = DiffGIVAE.from_sd15(tmp_path / "sd15")
    w = vae.ae.encoder.conv_in.weight
    assert torch.equal(w[:, :3], rgb.encoder.conv_in.weight) and (w[:, 3] == 0).all()
    out_w = vae.ae.decoder.conv_out.weight
    assert torch.equal(out_w[:3], rgb.decoder.conv_out.weight) and (out_w[3] == 0).all()
    assert (vae.ae.decoder.conv_out.bias[3] == 0).all()
    with pytest.raises(FileNotFoundError):
        DiffGIVAE.from_sd15(tmp_path / "nowhere")


def test_normal_loss_alone_reaches_the_first_encoder_convolution(batch):
    x, _ = batch
    torch.manual_seed(0)
    vae = DiffGIVAE("tiny")
    recon, _ = vae(x, sample=False)
    recon = torch.cat([recon[:, :3], x[:, 3:] + 0.1 * recon[:, 3:]], dim=1)  # keep a mesh to extract
    loss = normal_loss(recon, x, size=32)
    loss.backward()
    g = vae.ae.encoder.conv_in.weight.grad
    assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0


def test_loss_terms_and_bad_input(batch):
    x, _ = batch
    vae = DiffGIVAE("tiny")
    recon, post = vae(x)
    terms = vae_loss(recon, x, post, l_normal=0.0)
    assert set(terms) == {"pos", "tsdf", "kl", "normal", "total"} and terms["total"] > 0
    with pytest.raises(ValueError, match="NaN"):
        vae.encode(torch.full_like(x, float("nan")))
    with pytest.raises(ValueError, match=r"\(B, 4, R, R\)"):
        vae.encode(x[:, :3])
    with pytest.raises(ValueError, match="unknown VAE layout"):
        DiffGIVAE("huge")


def test_position_loss_weighs_the_background_down(batch):
    x, _ = batch
    inside = x[:, 3:4] > -0.6  # the charts and a band around them
    assert inside.any() and (~inside).any()
    off_inside = x.clone()
    off_inside[:, :3] += 0.1 * inside
    off_outside = x.clone()
    off_outside[:, :3] += 0.1 * ~inside
    # the plain mean with weight 1; background errors do not count with weight 0
    assert torch.allclose(position_loss(off_inside, x), (off_inside[:, :3] - x[:, :3]).abs().mean())
    assert position_loss(off_outside, x, outside=0.0) == 0
    assert torch.allclose(position_loss(off_inside, x, outside=0.0), torch.tensor(0.1), atol=1e-6)
    half = position_loss(off_outside, x, outside=0.5)
    assert 0 < half < position_loss(off_outside, x)
    assert torch.allclose(vae_loss(off_outside, x, None, l_normal=0.0, pos_outside=0.0)["pos"], torch.tensor(0.0))
    with pytest.raises(ValueError, match="outside weight"):
        position_loss(x, x, outside=2.0)

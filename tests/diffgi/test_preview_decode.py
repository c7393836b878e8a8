"""The preview decoder: its network, its place in a pipeline folder, its ONNX export and the drape it makes."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from helpers import tiny_drape_pipeline

from diffgi.garment import templates
from diffgi.models.preview_decoder import PreviewDecoder
from diffgi.pipeline import DrapePipeline


@pytest.fixture(scope="module")
def drape_pipe():
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def tee():
    return templates.make("tee", design=templates.Design())


class AveragedDecoder(torch.nn.Module):
    """A stand-in preview decoder that is exactly the pipeline decoder's positions averaged 2 x 2."""

    upscale = 4

    def __init__(self, vae) -> None:
        super().__init__()
        self.vae = vae

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return F.avg_pool2d(self.vae.decode(z)[:, :3].double(), 2).float()


def test_the_network_gives_positions_at_four_times_the_latent_and_round_trips(tmp_path):
    torch.manual_seed(0)
    net = PreviewDecoder([8, 8, 16], layers=1, groups=4).eval()
    z = torch.randn(2, 4, 8, 8)
    assert net.upscale == 4 and tuple(net(z).shape) == (2, 3, 32, 32)
    net.save_pretrained(tmp_path / "p")
    back = PreviewDecoder.from_pretrained(tmp_path / "p").eval()
    with torch.no_grad():
        assert torch.equal(back(z), net(z))
        plain = net(z)
        net.use_subpixel_upsampling()
        np.testing.assert_allclose(net(z).numpy(), plain.numpy(), atol=1e-5)  # the same map, faster
    with pytest.raises(ValueError, match="multiple of groups"):
        PreviewDecoder([8, 12], groups=8)


def test_a_preview_decode_meshes_the_preview_decoders_positions_at_half_resolution(drape_pipe, tee):
    """With a preview decoder that is the decoder averaged 2 x 2, the preview drape is the half-resolution drape."""
    pipe = _copy(drape_pipe)
    pipe.preview = AveragedDecoder(pipe.vae)
    quick = pipe(tee, seed=4, preview_decode=True, relax=0, collide=False)
    coarse = pipe(tee, seed=4, mesh_resolution=128, relax=0, collide=False)
    assert torch.equal(quick.latent, coarse.latent)
    assert quick.gi.position.shape == coarse.gi.position.shape  # repeated back to the full resolution
    np.testing.assert_allclose(quick.mesh.verts_v3, coarse.mesh.verts_v3, atol=1e-5)
    assert np.array_equal(quick.mesh.faces_f3, coarse.mesh.faces_f3)
    assert pipe(tee, seed=4, preview_decode=True, mesh_resolution=128, relax=0, collide=False).mesh.verts_v3.shape \
        == quick.mesh.verts_v3.shape


def _copy(pipe):
    return copy.copy(pipe)


def test_a_preview_decode_is_refused_clearly(drape_pipe, tee):
    with pytest.raises(ValueError, match="no preview decoder"):
        drape_pipe(tee, preview_decode=True)
    pipe = _copy(drape_pipe)
    pipe.preview = AveragedDecoder(pipe.vae)
    with pytest.raises(ValueError, match="mesh_resolution=64 differs"):
        pipe(tee, preview_decode=True, mesh_resolution=64)
    with pytest.raises(ValueError, match="needs exact_boundary"):
        pipe(tee, preview_decode=True, exact_boundary=False)


def test_a_folder_keeps_its_preview_decoder_and_runs_it_by_onnx(drape_pipe, tee, tmp_path, monkeypatch):
    monkeypatch.setenv("DIFFGI_CACHE", str(tmp_path / "cache"))
    pipe = _copy(drape_pipe)
    torch.manual_seed(1)
    pipe.preview = PreviewDecoder([8, 8, 16], groups=4).eval()
    pipe.save_pretrained(tmp_path / "pipe")
    assert json.loads((tmp_path / "pipe" / "pipeline.json").read_text())["preview"] == "preview"
    back = DrapePipeline.from_pretrained(tmp_path / "pipe", runtime="onnx")
    assert back.runtime.name == "onnx", back.runtime.reason
    assert back.runtime.decode_preview is not None
    z = torch.randn(1, 4, 32, 32)
    with torch.no_grad():
        want = pipe.preview(pipe._raw(z))[0]
    np.testing.assert_allclose(back._decode_preview(z).numpy(), want.numpy(), atol=1e-4)
    torch_back = DrapePipeline.from_pretrained(tmp_path / "pipe", runtime="torch")
    np.testing.assert_allclose(torch_back._decode_preview(z).numpy(), want.numpy(), atol=1e-5)
    quick = back(tee, seed=2, preview_decode=True, relax=0, collide=False)
    assert np.isfinite(quick.mesh.verts_v3).all() and len(quick.mesh.verts_v3) > 0
    # a folder without one says so in pipeline.json and loads none
    _copy(drape_pipe).save_pretrained(tmp_path / "plain")
    assert json.loads((tmp_path / "plain" / "pipeline.json").read_text())["preview"] == ""
    assert DrapePipeline.from_pretrained(tmp_path / "plain", runtime="torch").preview is None

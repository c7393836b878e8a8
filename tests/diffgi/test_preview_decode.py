"""The preview decoder: its network, its place in a pipeline folder, its ONNX export and the drape it makes."""

from __future__ import annotations

import copy
import dataclasses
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


def _finishing(drape_pipe, **kw) -> DrapePipeline:
    """The tiny pipeline with a finish that relaxes and pushes out (coarse first) and the averaged preview decoder."""
    config = dataclasses.replace(drape_pipe.config, relax=4, relax_rounds=2, relax_inner=4, smooth=2, finish_coarsen=2,
                                 fine_relax=2, push_out="start", fine_push_out="nearest", preview="preview",
                                 frame_scale=0.1, **kw)
    pipe = DrapePipeline(drape_pipe.vae, drape_pipe.generator, config)
    pipe.preview = AveragedDecoder(pipe.vae)
    pipe.body = drape_pipe.body
    return pipe


def test_a_drape_hands_out_its_preview_on_the_way_as_a_preview_drape_makes_it(drape_pipe, tee):
    """``on_preview``: an edit's preview (its held panels carried by the last drape's finish) is, bit for bit, what a
    preview drape makes of the same latent, and the drape is the same with or without it."""
    from diffgi.pipeline import Edit

    pipe = _finishing(drape_pipe)
    design = templates.Design()
    shorter = templates.make("tee", design=dataclasses.replace(design, sleeve_length=design.sleeve_length - 4))
    sleeves = tuple(n for n in tee.panel_names if "sleeve" in n)
    first = pipe(tee, seed=4, keep_for_edits=True)
    edit = Edit(first, sleeves)
    got = []
    full = pipe(shorter, seed=4, edit=edit, keep_for_edits=True, on_preview=got.append)
    assert len(got) == 1 and "preview" in full.timings
    alone = pipe(shorter, seed=4, edit=edit, relax=0, preview_decode=True, carry_finish=True)
    assert torch.equal(got[0].latent, alone.latent) and torch.equal(got[0].latent, full.latent)
    np.testing.assert_array_equal(got[0].mesh.verts_v3, alone.mesh.verts_v3)
    np.testing.assert_array_equal(got[0].gi.position, alone.gi.position)
    assert got[0].pushed_out == alone.pushed_out > 0
    plain = pipe(shorter, seed=4, edit=edit, keep_for_edits=True)
    np.testing.assert_array_equal(full.mesh.verts_v3, plain.mesh.verts_v3)
    np.testing.assert_array_equal(full.finish_offset, plain.finish_offset)
    uncarried = pipe(shorter, seed=4, edit=edit, relax=0, preview_decode=True)
    assert not np.allclose(got[0].mesh.verts_v3, uncarried.mesh.verts_v3)  # the held panels were carried
    seen = []
    drape_pipe(tee, seed=4, on_preview=seen.append)  # no preview decoder: no preview, a drape all the same
    pipe(tee, seed=4, preview_decode=True, relax=0, on_preview=seen.append)  # a preview itself: none either
    assert seen == []


def test_a_coarse_finish_may_start_from_the_preview_decoders_positions(drape_pipe, tee):
    """``coarse_decode = "preview"``: the coarse finish starts from the preview decoder's positions while the full
    decode runs beside it; with a preview decoder that is the decode averaged down, the drape is the usual one."""
    full = _finishing(drape_pipe)(tee, seed=6)
    early = _finishing(drape_pipe, coarse_decode="preview")
    # the averages are summed in another order (a float32 ulp apart at a few pixels), which the push-outs may carry
    # to a few hundredths of a millimetre
    np.testing.assert_allclose(early(tee, seed=6).mesh.verts_v3, full.mesh.verts_v3, atol=1e-4)

    class Shifted(AveragedDecoder):
        def forward(self, z):
            return super().forward(z) + 0.02

    early.preview = Shifted(early.vae)
    assert not np.allclose(early(tee, seed=6).mesh.verts_v3, full.mesh.verts_v3, atol=1e-3)
    with pytest.raises(ValueError, match="coarse_decode 'half'"):
        dataclasses.replace(early.config, coarse_decode="half")
    with pytest.raises(ValueError, match="needs a preview decoder"):
        dataclasses.replace(early.config, coarse_decode="preview", preview="")

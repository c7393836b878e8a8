"""The drape pipeline's networks by ONNX Runtime: exported once, checked against torch, cached, and torch as the
fallback whenever that cannot be done."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch
from helpers import REPO, tiny_drape_pipeline

from diffgi import runtime
from diffgi.garment import templates
from diffgi.pipeline import DrapePipeline

pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipe") / "drape"
    tiny_drape_pipeline().save_pretrained(root)
    return root


@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture
def cache(cache_root, monkeypatch):
    """The module's export cache: the tiny networks are exported once for all the tests that may share them."""
    monkeypatch.setenv("DIFFGI_CACHE", str(cache_root))
    return cache_root / "onnx"


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DIFFGI_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "onnx"


def _exports(cache) -> set[str]:
    return {p.name for p in cache.iterdir()} if cache.exists() else set()


@pytest.fixture(scope="module")
def skirt():
    return templates.make("skirt")


def test_the_onnx_networks_match_torch_and_so_does_the_drape(folder, cache, skirt):
    pt = DrapePipeline.from_pretrained(folder, runtime="torch")
    po = DrapePipeline.from_pretrained(folder, runtime="onnx")
    assert pt.runtime.name == "torch" and po.runtime.name == "onnx", po.runtime.reason
    z = torch.randn(3, 4, 32, 32, generator=torch.Generator().manual_seed(5))
    t = torch.tensor([0.0, 0.5, 1.0])
    occ = torch.rand(3, 1, 256, 256, generator=torch.Generator().manual_seed(6)) * 2 - 1
    with torch.no_grad():  # a batch of 3 and inputs the export never saw
        assert torch.allclose(po.runtime.velocity(z, t, occupancy=occ), pt.generator(z, t, occupancy=occ),
                              atol=runtime.TOLERANCE)
        assert torch.allclose(po.runtime.decode(z[:1]), pt.vae.decode(z[:1]), atol=runtime.TOLERANCE)
    # the recording decoder: the decode and its GroupNorm statistics, as torch's
    from diffgi.models.region_decode import decode_recording

    x_o, s_o = po.runtime.decode_recording(z[:1])
    x_t, s_t = decode_recording(pt.vae.ae, z[:1])
    assert torch.allclose(x_o, x_t, atol=runtime.TOLERANCE) and s_o.count == s_t.count
    for name in s_t.sum:
        for got, want in ((s_o.sum[name], s_t.sum[name]), (s_o.sq[name], s_t.sq[name])):
            assert (got - want).abs().max() / want.abs().max().clamp_min(1.0) <= runtime.TOLERANCE, name
    a, b = pt(skirt, seed=2, collide=False), po(skirt, seed=2, collide=False)
    assert np.array_equal(a.mesh.faces_f3, b.mesh.faces_f3)
    assert (a.latent - b.latent).abs().max() <= runtime.TOLERANCE
    assert np.abs(a.gi.position - b.gi.position).max() <= 10 * runtime.TOLERANCE
    for digest in _exports(cache):
        assert sorted(p.name for p in (cache / digest).iterdir()) == [
            "decoder.json", "decoder.onnx", "decoder_recording.json", "decoder_recording.onnx", "generator.json",
            "generator.onnx"]


def test_the_export_is_made_once_and_read_after(folder, cache, monkeypatch):
    DrapePipeline.from_pretrained(folder, runtime="onnx")

    def no_export(*args, **kwargs):
        raise AssertionError("exported again")

    monkeypatch.setattr(torch.onnx, "export", no_export)
    assert DrapePipeline.from_pretrained(folder, runtime="onnx").runtime.name == "onnx"


def test_other_weights_get_their_own_export(folder, cache, tmp_path):
    changed = DrapePipeline.from_pretrained(folder, runtime="torch")
    with torch.no_grad():
        next(iter(changed.generator.parameters())).add_(0.01)
    changed.save_pretrained(tmp_path / "other")
    assert DrapePipeline.from_pretrained(folder, runtime="onnx").runtime.name == "onnx"
    before = _exports(cache)
    assert DrapePipeline.from_pretrained(tmp_path / "other", runtime="onnx").runtime.name == "onnx"
    assert len(_exports(cache) - before) == 1


def test_a_changed_network_source_is_exported_afresh(folder, cache, monkeypatch, tmp_path):
    DrapePipeline.from_pretrained(folder, runtime="onnx")
    before = _exports(cache)
    edited = tmp_path / "unet.py"
    edited.write_text("# an edited forward\n")
    real = runtime.code_files
    monkeypatch.setattr(runtime, "code_files", lambda *nets: [*real(*nets), edited])
    assert DrapePipeline.from_pretrained(folder, runtime="onnx").runtime.name == "onnx"
    assert len(_exports(cache) - before) == 1
    names = {p.name for p in real(DrapePipeline.from_pretrained(folder, runtime="torch").generator)}
    assert {"unet.py", "conditioning.py", "runtime.py"} <= names


def test_an_export_that_differs_from_torch_is_not_used(folder, fresh_cache, monkeypatch):
    cache = fresh_cache
    real = runtime.OnnxModule.outputs
    monkeypatch.setattr(runtime.OnnxModule, "outputs", lambda self, *a, **k: [t + 1e-3 for t in real(self, *a, **k)])
    pipe = DrapePipeline.from_pretrained(folder, runtime="onnx")
    assert pipe.runtime.name == "torch" and "the ONNX export differs from torch by 1.0" in pipe.runtime.reason
    assert not list(cache.rglob("*.onnx"))  # nothing unchecked is kept


def test_without_onnxruntime_the_pipeline_runs_on_torch(folder, cache, monkeypatch, skirt):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    pipe = DrapePipeline.from_pretrained(folder, runtime="onnx")
    assert pipe.runtime.name == "torch" and pipe.runtime.reason == "onnxruntime is not installed"
    assert len(pipe(skirt, seed=0, collide=False).mesh.faces_f3) > 0


def test_the_runtime_is_chosen_by_the_environment(folder, fresh_cache, monkeypatch):
    monkeypatch.setenv("DIFFGI_RUNTIME", "torch")
    assert DrapePipeline.from_pretrained(folder).runtime.name == "torch" and not fresh_cache.exists()
    monkeypatch.setenv("DIFFGI_RUNTIME", "ONNX")
    assert DrapePipeline.from_pretrained(folder).runtime.name == "onnx"
    monkeypatch.setenv("DIFFGI_RUNTIME", "tensorrt")
    with pytest.raises(ValueError, match="DIFFGI_RUNTIME='tensorrt': choose onnx or torch"):
        DrapePipeline.from_pretrained(folder)
    with pytest.raises(ValueError, match="runtime 'tpu'"):
        DrapePipeline.from_pretrained(folder, runtime="tpu")


def test_the_session_follows_torch_threads(folder, cache):
    pipe = DrapePipeline.from_pretrained(folder, runtime="onnx")
    dec = pipe.runtime.decode
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = dec.session()
        assert dec.session() is one
        torch.set_num_threads(2)
        two = dec.session()
        assert two is not one and two.get_session_options().intra_op_num_threads == 2
        torch.set_num_threads(1)
        assert dec.session() is one  # kept per thread count
    finally:
        torch.set_num_threads(before)


@pytest.mark.skipif(not (REPO / "resources" / "weights" / "drape" / "pipeline.json").is_file(), reason="no weights")
def test_the_shipped_networks_match_torch(fresh_cache):
    cache = fresh_cache
    po = DrapePipeline.from_pretrained(runtime="onnx")
    assert po.runtime.name == "onnx", po.runtime.reason
    record = next(cache.rglob("generator.json")).read_text()
    assert '"max_abs_diff"' in record
    pt = DrapePipeline.from_pretrained(runtime="torch")
    g = torch.Generator().manual_seed(3)
    z = torch.randn(2, 4, 32, 32, generator=g)
    occ = torch.rand(2, 4, 256, 256, generator=g) * 2 - 1
    t = torch.tensor([0.1, 0.9])
    with torch.no_grad():
        assert (po.runtime.velocity(z, t, occupancy=occ) - pt.generator(z, t, occupancy=occ)).abs().max() <= 1e-4
        assert (po.runtime.decode(z[:1]) - pt.vae.decode(z[:1])).abs().max() <= 1e-4

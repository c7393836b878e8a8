"""UNet-Tiny: shapes, occupancy wired into every level, presets, save/load, learning, bad input."""

from __future__ import annotations

import json

import pytest
import torch
from helpers import perturbed, velocity_fit_losses

from diffgi.models.dit import LabelDiT
from diffgi.models.serial import count_parameters
from diffgi.models.unet import UNET_PRESETS, UNetTiny, unet_from_preset


def _unet() -> UNetTiny:
    torch.manual_seed(0)
    return UNET_PRESETS["UNet-Test"]().eval()


def _pattern(batch: int = 2, seed: int = 0) -> torch.Tensor:
    """``(B, 1, 256, 256)`` 0/1 maps: a few random rectangles (panels)."""
    g = torch.Generator().manual_seed(seed)
    occ = torch.zeros(batch, 1, 256, 256)
    for b in range(batch):
        for _ in range(3):
            r, c = torch.randint(0, 200, (2,), generator=g).tolist()
            h, w = torch.randint(20, 56, (2,), generator=g).tolist()
            occ[b, 0, r : r + h, c : c + w] = 1
    return occ


def test_shapes_zero_start_and_sizes():
    m = _unet()
    x, t = torch.randn(2, 4, 32, 32), torch.rand(2)
    v = m(x, t, occupancy=_pattern())
    assert v.shape == (2, 4, 32, 32) and torch.equal(v, torch.zeros_like(v))
    tiny = UNET_PRESETS["UNet-Tiny"]()
    assert 1e6 < count_parameters(tiny) < 5e6
    assert count_parameters(m) < 1e5
    assert tiny.config["channels"] == [64, 96, 128, 160]
    with pytest.raises(ValueError, match="unknown UNet preset"):
        unet_from_preset("UNet-Huge")


def test_occupancy_changes_output_locally_and_per_sample():
    m = perturbed(_unet())
    x, t, occ = torch.randn(2, 4, 32, 32), torch.rand(2), _pattern()
    edited = occ.clone()
    edited[1, 0, 0:40, 0:40] = 1 - edited[1, 0, 0:40, 0:40]  # edit a corner of sample 1 ("a sleeve")
    with torch.no_grad():
        a, b = m(x, t, occupancy=occ), m(x, t, occupancy=edited)
        tsdf = m(x, t, occupancy=occ * 2 - 1)  # a signed map in [-1, 1] is accepted too
    assert torch.equal(a[0], b[0])  # no leak across the batch
    diff = (a[1] - b[1]).abs().sum(dim=0)  # (32, 32)
    assert diff.max() > 1e-3
    assert diff[:8, :8].mean() > 5 * diff[24:, 24:].mean()  # the change is strongest near the edit
    assert (a - tsdf).abs().max() > 1e-3


def test_occupancy_reaches_every_skip_level_and_the_bottleneck():
    m = perturbed(_unet())
    x, t = torch.randn(2, 4, 32, 32), torch.rand(2)
    occ = _pattern().requires_grad_(True)
    seen: dict[int, torch.Tensor] = {}

    def keep(level):
        def hook(module, inputs, output):
            output.retain_grad()
            seen[level] = output

        return hook

    handles = [inj.register_forward_hook(keep(i)) for i, inj in enumerate(m.inject)]
    m(x, t, occupancy=occ).square().sum().backward(retain_graph=True)
    for h in handles:
        h.remove()
    sides = [seen[i].shape[-1] for i in range(len(m.inject))]
    assert sides == [32, 16, 8, 4]  # three skip levels and the bottleneck
    for level, out in seen.items():  # each injection reaches the output...
        assert out.grad is not None and out.grad.abs().sum() > 0, level
        (g,) = torch.autograd.grad(out.sum(), occ, retain_graph=True)  # ...and depends on the map
        assert g.abs().sum() > 0, level
    assert occ.grad.abs().sum() > 0


def test_removing_any_one_injection_changes_the_output():
    m = perturbed(_unet())
    x, t, occ = torch.randn(1, 4, 32, 32), torch.rand(1), _pattern(1)
    with torch.no_grad():
        full = m(x, t, occupancy=occ)
        for level, inj in enumerate(m.inject):
            handle = inj.register_forward_hook(lambda mod, i, out: torch.zeros_like(out))
            cut = m(x, t, occupancy=occ)
            handle.remove()
            assert (cut - full).abs().max() > 1e-4, level


def test_save_and_load_are_exact(tmp_path):
    m = perturbed(_unet())
    m.save_pretrained(tmp_path / "unet")
    back = UNetTiny.from_pretrained(tmp_path / "unet", expect={"channels": (8, 8, 16, 16)}).eval()
    a, b = m.state_dict(), back.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    x, t, occ = torch.randn(1, 4, 32, 32), torch.rand(1), _pattern(1)
    with torch.no_grad():
        assert torch.equal(m(x, t, occupancy=occ), back(x, t, occupancy=occ))
    with pytest.raises(ValueError, match="holds a 'UNetTiny', not a LabelDiT"):
        LabelDiT.from_pretrained(tmp_path / "unet")
    cfg = json.loads((tmp_path / "unet" / "config.json").read_text())
    (tmp_path / "unet" / "config.json").write_text(json.dumps({**cfg, "channels": [8, 8, 16, 32]}))
    with pytest.raises(ValueError, match="do not fit"):
        UNetTiny.from_pretrained(tmp_path / "unet")
    (tmp_path / "unet" / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="JSON"):
        UNetTiny.from_pretrained(tmp_path / "unet")
    (tmp_path / "unet" / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "unet" / "model.safetensors").write_bytes(b"\x00" * 16)
    with pytest.raises(ValueError, match="safetensors"):
        UNetTiny.from_pretrained(tmp_path / "unet")
    (tmp_path / "unet" / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        UNetTiny.from_pretrained(tmp_path / "unet")


def test_adam_steps_reduce_the_flow_loss():
    torch.manual_seed(0)
    m = _unet().train()
    occ = _pattern(4, seed=1)
    x1 = torch.nn.functional.avg_pool2d(occ, 8).repeat(1, 4, 1, 1)  # a target the pattern decides
    x0, t = torch.randn(4, 4, 32, 32), torch.rand(4)
    losses = velocity_fit_losses(m, x0, x1, t, {"occupancy": occ}, steps=20, lr=3e-3)
    assert losses[-1] < 0.7 * losses[0]


def test_bad_input():
    m = _unet()
    x, t, occ = torch.randn(2, 4, 32, 32), torch.rand(2), _pattern()
    with pytest.raises(ValueError, match=r"occupancy must be \(2, 1, 256, 256\)"):
        m(x, t, occupancy=occ[:, :, ::2, ::2])
    with pytest.raises(ValueError, match="occupancy must be"):
        m(x, t, occupancy=occ[:1])
    with pytest.raises(ValueError, match=r"in \[-1, 1\]"):
        m(x, t, occupancy=occ * 15)  # a TSDF in pixels, not divided by the truncation
    with pytest.raises(ValueError, match="finite"):
        m(x, t, occupancy=torch.full_like(occ, float("nan")))
    with pytest.raises(ValueError, match="float map"):
        m(x, t, occupancy=occ.bool())
    with pytest.raises(ValueError, match=r"\(B, 4, 32, 32\)"):
        m(x[:, :3], t, occupancy=occ)
    with pytest.raises(ValueError, match=r"t must be \(2,\)"):
        m(x, torch.rand(5), occupancy=occ)
    with pytest.raises(ValueError, match="groups"):
        UNetTiny(channels=(6, 8, 16, 16), groups=4)
    with pytest.raises(ValueError, match="one occupancy width per level"):
        UNetTiny(channels=(8, 8, 16, 16), occ_channels=(4, 4), groups=4)


def test_placement_channels_feed_the_unet():
    """A 4-channel pattern map (TSDF and placement): accepted, and the placement changes the velocity."""
    torch.manual_seed(0)
    m = perturbed(unet_from_preset("UNet-Test", cond_channels=4).eval())
    assert m.config["cond_channels"] == 4
    x, t, occ = torch.randn(1, 4, 32, 32), torch.rand(1), _pattern(1)
    a_place = torch.cat([occ, 0.5 * occ.expand(-1, 3, -1, -1)], dim=1)
    b_place = torch.cat([occ, -0.5 * occ.expand(-1, 3, -1, -1)], dim=1)
    with torch.no_grad():
        a, b = m(x, t, occupancy=a_place), m(x, t, occupancy=b_place)
    assert (a - b).abs().max() > 1e-4  # where the panels start the drape matters
    with pytest.raises(ValueError, match=r"occupancy must be \(1, 4, 256, 256\)"):
        m(x, t, occupancy=occ)
    with pytest.raises(ValueError, match="cond_channels must be at least 1"):
        UNetTiny(cond_channels=0)

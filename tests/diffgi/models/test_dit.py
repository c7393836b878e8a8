"""The label and image DiTs: shapes, AdaLN-Zero start, conditioning wiring, presets, save/load, learning."""

from __future__ import annotations

import json

import pytest
import torch
from helpers import perturbed, velocity_fit_losses

from diffgi.models.dit import DIT_PRESETS, ImageDiT, LabelDiT, dit_from_preset
from diffgi.models.serial import count_parameters


def _label_dit(input_size: int = 32) -> LabelDiT:
    torch.manual_seed(0)
    return DIT_PRESETS["DiT-Tiny"](num_classes=3, input_size=input_size).eval()


def _image_dit(input_size: int = 32) -> ImageDiT:
    torch.manual_seed(0)
    return DIT_PRESETS["DiT-Tiny"](ImageDiT, cond_dim=12, input_size=input_size).eval()


def test_shapes_and_zero_initial_velocity():
    x, t = torch.randn(2, 4, 32, 32), torch.tensor([0.0, 1.0])
    v = _label_dit()(x, t, labels=torch.tensor([0, 3]))
    assert v.shape == (2, 4, 32, 32) and torch.equal(v, torch.zeros_like(v))
    v = _image_dit()(x, t, tokens=torch.randn(2, 5, 12))
    assert v.shape == (2, 4, 32, 32) and torch.equal(v, torch.zeros_like(v))
    # the zero comes from the final layer alone: the blocks' gates are zero, the rest is not
    m = _label_dit()
    assert (m.blocks[0].adaLN_modulation[-1].weight == 0).all() and (m.final_layer.linear.weight == 0).all()
    assert m.blocks[0].mlp[0].weight.abs().sum() > 0 and m.y_embedder.weight.abs().sum() > 0


def test_label_changes_output_per_sample():
    m = perturbed(_label_dit())
    x, t = torch.randn(2, 4, 32, 32), torch.rand(2)
    with torch.no_grad():
        a = m(x, t, labels=torch.tensor([0, 1]))
        b = m(x, t, labels=torch.tensor([0, 2]))
        null = m(x, t, labels=m.null_labels(2))
    assert torch.equal(a[0], b[0])  # sample 0 kept its label: no leak across the batch
    assert (a[1] - b[1]).abs().max() > 1e-3
    assert (a - null).abs().amax(dim=(1, 2, 3)).min() > 1e-3
    with torch.no_grad():  # time is wired too
        assert (m(x, t + 0.3, labels=torch.tensor([0, 1])) - a).abs().max() > 1e-3


def test_tokens_change_output_through_cross_attention():
    m = perturbed(_image_dit())
    x, t = torch.randn(2, 4, 32, 32), torch.rand(2)
    tokens = torch.randn(2, 6, 12)
    bump = torch.randn(2, 6, 12)
    bump = bump - bump.mean(dim=1, keepdim=True)  # same mean token: the pooled AdaLN input is unchanged
    with torch.no_grad():
        a = m(x, t, tokens=tokens)
        b = m(x, t, tokens=tokens + bump)
        null = m(x, t, tokens=m.null_tokens(tokens))
    assert (a - b).abs().amax(dim=(1, 2, 3)).min() > 1e-3  # so this difference is the cross-attention's
    assert (a - null).abs().amax(dim=(1, 2, 3)).min() > 1e-3


def test_condition_dropout_helpers():
    m = _label_dit()
    labels = torch.tensor([0, 1, 2, 1])
    assert torch.equal(m.drop_labels(labels, 1.0), torch.full((4,), 3))
    assert torch.equal(m.drop_labels(labels, 0.0), labels)
    dropped = m.drop_labels(torch.zeros(4000, dtype=torch.long), 0.1, generator=torch.Generator().manual_seed(0))
    assert 300 < int((dropped == 3).sum()) < 500
    tokens = torch.randn(64, 3, 12)
    out = ImageDiT.drop_tokens(tokens, 0.5, generator=torch.Generator().manual_seed(0))
    zeroed = (out == 0).flatten(1).all(dim=1)
    kept = (out == tokens).flatten(1).all(dim=1)
    assert bool((zeroed ^ kept).all()) and 10 < int(zeroed.sum()) < 54  # whole samples, about half
    with pytest.raises(ValueError, match="probability"):
        m.drop_labels(labels, 1.5)


def test_presets_match_the_dit_paper_sizes():
    # DiT paper, Table 1: S/2 33M, B/2 130M, L/2 458M parameters (1000 classes, learned sigma)
    with torch.device("meta"):
        sizes = {name: count_parameters(DIT_PRESETS[name](num_classes=1000)) / 1e6 for name in DIT_PRESETS}
        image_l = dit_from_preset("DiT-L/2", ImageDiT, cond_dim=1024)
    for name, ref in {"DiT-S/2": 33, "DiT-B/2": 130, "DiT-L/2": 458}.items():
        assert abs(sizes[name] - ref) / ref < 0.02, (name, sizes[name])
    assert sizes["DiT-Tiny"] < 1 and count_parameters(image_l) > sizes["DiT-L/2"] * 1e6
    assert len(image_l.blocks) == 24 and image_l.blocks[0].cross_attn is not None
    with pytest.raises(ValueError, match="unknown DiT preset"):
        dit_from_preset("DiT-XL/2")


def test_save_and_load_are_exact(tmp_path):
    m = perturbed(_label_dit())
    m.save_pretrained(tmp_path / "dit")
    assert sorted(p.name for p in (tmp_path / "dit").iterdir()) == ["config.json", "model.safetensors"]
    back = LabelDiT.from_pretrained(tmp_path / "dit", expect={"hidden_size": 64}).eval()
    assert back.config == m.config
    a, b = m.state_dict(), back.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    x, t, y = torch.randn(2, 4, 32, 32), torch.rand(2), torch.tensor([1, 3])
    with torch.no_grad():
        assert torch.equal(m(x, t, labels=y), back(x, t, labels=y))
    with pytest.raises(ValueError, match="holds a 'LabelDiT', not a ImageDiT"):
        ImageDiT.from_pretrained(tmp_path / "dit")
    with pytest.raises(ValueError, match="hidden_size=64, but hidden_size=768"):
        LabelDiT.from_pretrained(tmp_path / "dit", expect={"hidden_size": 768})
    cfg = json.loads((tmp_path / "dit" / "config.json").read_text())
    (tmp_path / "dit" / "config.json").write_text(json.dumps({**cfg, "depth": 3}))
    with pytest.raises(ValueError, match="do not fit"):
        LabelDiT.from_pretrained(tmp_path / "dit")
    (tmp_path / "dit" / "config.json").write_text(json.dumps({**cfg, "dropout": 0.1}))
    with pytest.raises(ValueError, match="does not describe"):
        LabelDiT.from_pretrained(tmp_path / "dit")
    (tmp_path / "dit" / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="no model.safetensors"):
        LabelDiT.from_pretrained(tmp_path / "dit")
    with pytest.raises(FileNotFoundError, match="no config.json"):
        LabelDiT.from_pretrained(tmp_path / "nowhere")


def test_image_dit_round_trip(tmp_path):
    m = perturbed(_image_dit(input_size=8))
    m.save_pretrained(tmp_path / "img")
    back = ImageDiT.from_pretrained(tmp_path / "img")
    x, t, c = torch.randn(1, 4, 8, 8), torch.rand(1), torch.randn(1, 3, 12)
    with torch.no_grad():
        assert torch.equal(m(x, t, tokens=c), back(x, t, tokens=c))


@pytest.mark.parametrize("kind", ["label", "image"])
def test_adam_steps_reduce_the_flow_loss(kind):
    torch.manual_seed(0)
    m = (_label_dit if kind == "label" else _image_dit)(input_size=8).train()
    x1, x0, t = torch.randn(4, 4, 8, 8), torch.randn(4, 4, 8, 8), torch.rand(4)
    cond = {"labels": torch.tensor([0, 1, 2, 3])} if kind == "label" else {"tokens": torch.randn(4, 5, 12)}
    losses = velocity_fit_losses(m, x0, x1, t, cond, steps=25, lr=2e-3)
    assert losses[-1] < 0.7 * losses[0]


def test_bad_input():
    m = _label_dit()
    x, t = torch.randn(2, 4, 32, 32), torch.rand(2)
    with pytest.raises(ValueError, match=r"\(B, 4, 32, 32\)"):
        m(torch.randn(2, 4, 16, 16), t, labels=torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="in 0..3"):
        m(x, t, labels=torch.tensor([0, 4]))
    with pytest.raises(ValueError, match="integer class indices"):
        m(x, t, labels=torch.tensor([0.0, 1.0]))
    with pytest.raises(ValueError, match=r"t must be \(2,\)"):
        m(x, torch.rand(3), labels=torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="float tensor of flow times"):
        m(x, torch.tensor([10, 999]), labels=torch.tensor([0, 1]))
    assert m(x, torch.tensor(0.5), labels=torch.tensor([0, 1])).shape == x.shape  # a scalar t broadcasts
    with pytest.raises(ValueError, match=r"tokens must be \(2, N, 12\)"):
        _image_dit()(x, t, tokens=torch.randn(2, 5, 8))
    with pytest.raises(ValueError, match="num_heads"):
        LabelDiT(num_classes=2, hidden_size=66, num_heads=4, depth=1)
    with pytest.raises(ValueError, match="patch_size"):
        LabelDiT(num_classes=2, input_size=31, hidden_size=64, num_heads=2, depth=1)

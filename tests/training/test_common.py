"""Shared training pieces: config merging, per-step batches, EMA, pickle-free resumable checkpoints."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import load_file

from diffgi.models.vae import DiffGIVAE
from training.common.batches import StepBatchSampler, step_indices
from training.common.checkpoint import (
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    model_folder,
    save_checkpoint,
)
from training.common.config import load_config, parse_override
from training.common.ema import EMA

DEFAULTS = {"train": {"steps": 10, "lr": 1e-4, "name": "x", "flag": False}, "data": {"root": None}}


def test_config_file_then_overrides(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[train]\nsteps = 5\nname = "file"\n')
    cfg = load_config(DEFAULTS, path, ["train.lr=3e-4", "train.flag=true", "data.root=/some/where", "train.lr=1"])
    assert cfg == {"train": {"steps": 5, "lr": 1.0, "name": "file", "flag": True}, "data": {"root": "/some/where"}}
    assert DEFAULTS["train"]["steps"] == 10  # defaults untouched
    assert parse_override("a.b.c='q'") == {"a": {"b": {"c": "q"}}}
    with pytest.raises(ValueError, match="unknown config key 'train.stpes'"):
        load_config(DEFAULTS, None, ["train.stpes=3"])
    with pytest.raises(ValueError, match="takes a int"):
        load_config(DEFAULTS, None, ["train.steps=many"])
    with pytest.raises(ValueError, match="is a section"):
        load_config(DEFAULTS, None, ["train=3"])
    with pytest.raises(FileNotFoundError, match="no such config"):
        load_config(DEFAULTS, tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("[train\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(DEFAULTS, tmp_path / "bad.toml")


def test_batches_are_a_function_of_the_step():
    n, b = 10, 3
    full = list(StepBatchSampler(n, b, 0, 8, seed=1))
    assert list(StepBatchSampler(n, b, 5, 8, seed=1)) == full[5:]  # a resumed run sees the same batches
    assert step_indices(n, b, 6, seed=1) == full[6]
    flat = [i for batch in full for i in batch]
    assert sorted(flat[:10]) == list(range(10)) and sorted(flat[10:20]) == list(range(10))  # whole epochs
    assert flat[:10] != flat[10:20]  # each epoch reshuffled
    # two ranks split every global batch, together covering what one process of twice the batch sees
    r0, r1 = (list(StepBatchSampler(n, b, 0, 4, seed=1, rank=r, world=2)) for r in (0, 1))
    single = list(StepBatchSampler(n, 2 * b, 0, 4, seed=1))
    assert [x + y for x, y in zip(r0, r1, strict=True)] == single
    rot = list(StepBatchSampler(n, b, 0, 8, seed=1, rot90=True))
    assert [[i for i, _ in batch] for batch in rot] == full and {k for batch in rot for _, k in batch} == {0, 1, 2, 3}
    with pytest.raises(ValueError, match="empty"):
        StepBatchSampler(0, b, 0, 1)


def test_ema_follows_the_weights():
    model = torch.nn.Linear(3, 2)
    ema = EMA(model, decay=0.5)
    with torch.no_grad():
        model.weight.add_(1.0)
    before = ema.model.weight.clone()
    ema.update(model)  # first update: decay min(0.5, 1/10) = 0.1
    assert torch.allclose(ema.model.weight, 0.1 * before + 0.9 * model.weight)
    assert not ema.model.weight.requires_grad
    with pytest.raises(ValueError, match="decay"):
        EMA(model, decay=1.0)


def _trained(layout="tiny", steps=2):
    torch.manual_seed(0)
    vae = DiffGIVAE(layout)
    opt = torch.optim.AdamW(vae.parameters(), lr=1e-3)
    ema = EMA(vae, 0.9)
    x = torch.randn(1, 4, 16, 16)
    for _ in range(steps):
        opt.zero_grad()
        vae(x)[0].square().mean().backward()
        opt.step()
        ema.update(vae)
    return vae, opt, ema


def test_checkpoint_round_trip_without_pickle(tmp_path):
    vae, opt, ema = _trained()
    cfg = {"train": {"steps": 2}}
    torch.manual_seed(123)
    folder = save_checkpoint(tmp_path, 2, vae, opt, ema, cfg)
    expected_draw = torch.rand(3)
    assert sorted(p.name for p in folder.iterdir()) == ["ema", "model", "state.json", "trainer.safetensors"]
    assert DiffGIVAE.from_pretrained(folder / "model", layout="tiny")  # a plain model folder
    assert any(k.startswith("optimizer.") for k in load_file(str(folder / "trainer.safetensors")))
    assert not list(folder.rglob("*.pt")) and not list(folder.rglob("*.pkl"))

    vae2 = DiffGIVAE("tiny")
    opt2 = torch.optim.AdamW(vae2.parameters(), lr=1e-3)
    ema2 = EMA(vae2, 0.9)
    state = load_checkpoint(folder, vae2, opt2, ema2)
    assert state["step"] == 2 and state["config"] == cfg and ema2.updates == 2
    assert torch.equal(torch.rand(3), expected_draw)  # the RNG state came back
    for a, b in ((vae, vae2), (ema.model, ema2.model)):
        sa, sb = a.state_dict(), b.state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    o1, o2 = opt.state_dict(), opt2.state_dict()
    assert o1["param_groups"] == o2["param_groups"]
    assert all(torch.equal(o1["state"][k]["exp_avg_sq"], o2["state"][k]["exp_avg_sq"]) for k in o1["state"])
    assert model_folder(tmp_path) == folder / "ema" and model_folder(folder / "model") == folder / "model"

    with pytest.raises(ValueError, match="do not fit"):
        load_checkpoint(folder, DiffGIVAE("small"))
    with pytest.raises(ValueError, match="not a Linear"):
        load_checkpoint(folder, torch.nn.Linear(2, 2))
    with pytest.raises(FileNotFoundError, match="not a training checkpoint"):
        load_checkpoint(tmp_path / "nothing", vae2)
    with pytest.raises(FileNotFoundError, match="neither a model folder"):
        model_folder(tmp_path / "nothing")


def test_a_failed_save_keeps_the_previous_checkpoints(tmp_path, monkeypatch):
    vae, opt, ema = _trained()
    for step in (1, 2, 3, 4):
        save_checkpoint(tmp_path, step, vae, opt, ema, {}, keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["step-0000003", "step-0000004"]

    def broken(folder):
        raise OSError("disk full")

    monkeypatch.setattr(ema.model, "save_pretrained", broken)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(tmp_path, 5, vae, opt, ema, {}, keep=2)
    assert latest_checkpoint(tmp_path).name == "step-0000004"
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["step-0000003", "step-0000004"]

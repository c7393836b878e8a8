"""The drape student: its targets (the generator's ensemble mean), its training, and a pipeline that drapes by it."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from gen_fixtures import pattern_dataset, tiny_drape_pipeline, tiny_vae
from safetensors.torch import load_file

from diffgi.garment.templates import skirt
from diffgi.models.conditioning import pattern_condition
from diffgi.pipeline import DrapePipeline, Edit
from training import latents, student_targets
from training import train_student as ts
from training.add_preview import main as add_main
from training.common.config import load_config


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A latent cache of the tiny dataset, the tiny 64-px pipeline and the student targets made from them."""
    data, vae = pattern_dataset(tmp_path_factory), tiny_vae(tmp_path_factory)
    root = tmp_path_factory.mktemp("student")
    cache = latents.build_cache(data, vae, root / "cache", "train", variants=2, seed=1, image_size=32, batch=4,
                                progress=False)
    pipe = tiny_drape_pipeline(tmp_path_factory, 64)
    assert student_targets.main(["--cache", str(cache), "--pipeline", str(pipe), "--out", str(root / "t")]) == 0
    return cache, pipe, root / "t"


def _config(made, out, **train) -> dict:
    cache, pipe, targets = made
    overrides = [f"data.targets={targets}", f"data.cache={cache}", f"data.teacher={pipe}", f"run.out={out}",
                 "run.threads=1", "log.every=5", "log.val_every=40", "log.ckpt_every=30", "train.warmup=5",
                 "data.val_every=4"] + [f"train.{k}={v}" for k, v in train.items()]
    return load_config(ts.DEFAULTS, None, overrides)


def test_the_targets_are_the_mean_of_the_generators_ensemble(made, tmp_path, capsys):
    cache_dir, pipe_dir, targets = made
    t = load_file(str(targets / "targets-00000.safetensors"))
    cache = latents.load_cache(cache_dir)
    n = len(cache)
    assert t["rows"].tolist() == list(range(n)) and tuple(t["z"].shape) == (n, 4, 8, 8)
    pipe = DrapePipeline.from_pretrained(pipe_dir, runtime="torch")
    i = 3
    c = pattern_condition(cache.tensors["cond"][i:i + 1].float(), pipe.config.condition)
    k = student_targets.ENSEMBLE
    z = pipe._sample(pipe._noise(i, k), {"occupancy": c.expand(k, -1, -1, -1)}, None, student_targets.STEPS)
    torch.testing.assert_close(t["z"][i], z.mean(0), atol=1e-4, rtol=1e-4)
    one = pipe._sample(pipe._noise(i, 1), {"occupancy": c}, None, student_targets.STEPS)[0]
    assert not torch.allclose(t["z"][i], one, atol=1e-3)  # an average, not one sample
    # made again: nothing is redone; against another teacher: refused in one line
    before = (targets / "targets-00000.safetensors").stat().st_mtime_ns
    assert student_targets.main(["--cache", str(cache_dir), "--pipeline", str(pipe_dir), "--out", str(targets)]) == 0
    assert (targets / "targets-00000.safetensors").stat().st_mtime_ns == before
    record = json.loads((targets / "teacher.json").read_text())
    assert record["ensemble"] == k and record["steps"] == student_targets.STEPS
    other = tmp_path / "other"
    shutil.copytree(pipe_dir, other)
    with torch.no_grad():
        next(pipe.generator.parameters()).add_(0.01)
    pipe.generator.save_pretrained(other / "generator")
    capsys.readouterr()
    assert student_targets.main(["--cache", str(cache_dir), "--pipeline", str(other), "--out", str(targets)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("student_targets: error:") and "another teacher" in err and "\n" not in err


def test_training_brings_the_one_step_latent_to_the_ensembles_and_resumes_exactly(made, tmp_path):
    cfg = _config(made, tmp_path / "run", steps=120, lr=1e-3, ema_decay=0.5)
    condition = DrapePipeline.from_pretrained(made[1], runtime="torch").config.condition
    rows = ts.load_rows(made[2], made[0], condition)
    held = rows["garment"] % 4 == 0
    assert held.any() and not held.all()
    seen = torch.nonzero(~held)[:, 0]
    teacher = DrapePipeline.from_pretrained(made[1], runtime="torch").generator
    ts.train(cfg)
    trained = type(teacher).from_pretrained(tmp_path / "run" / "student").eval()
    before = ts.validate(teacher, rows, seen, condition)["teacher"]
    after = ts.validate(trained, rows, seen, condition)["teacher"]
    assert after < 0.6 * before, (after, before)
    # stopped at step 60 and resumed: the same weights as the run that went through
    ts.train(_config(made, tmp_path / "sliced", steps=120, lr=1e-3, ema_decay=0.5, stop_at=60))
    assert not (tmp_path / "sliced" / "student").exists()
    ts.train(_config(made, tmp_path / "sliced", steps=120, lr=1e-3, ema_decay=0.5), resume=True)
    again = type(teacher).from_pretrained(tmp_path / "sliced" / "student")
    for (k, a), b in zip(trained.state_dict().items(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    # into a pipeline folder: it drapes by the student in one evaluation
    folder = tmp_path / "pipe"
    shutil.copytree(made[1], folder)
    assert add_main(["--kind", "student", str(tmp_path / "run" / "student"), str(folder)]) == 0
    pipe = DrapePipeline.from_pretrained(folder, runtime="torch")
    assert pipe.config.student == "student" and pipe.student is not None
    pattern = skirt()
    got = pipe(pattern, student=True, relax=0)
    cond = pipe.condition(pattern, got.layout)[0]
    torch.testing.assert_close(got.latent, ts.student_latent(pipe.student, cond), atol=1e-5, rtol=1e-5)
    assert not torch.allclose(got.latent, pipe(pattern, relax=0).latent, atol=1e-3)
    # an edit holds the cells outside the edited panels bit for bit
    edited = pipe(pattern, student=True, relax=0, edit=Edit(got, (pattern.panel_names[0],)))
    mask = pipe.edit_mask([edited.gi.chart, got.gi.chart], [0])
    assert torch.equal(edited.latent[mask.expand_as(got.latent) == 0], got.latent[mask.expand_as(got.latent) == 0])
    # the ONNX Runtime export runs it too, to the runtime's tolerance
    onnx = DrapePipeline.from_pretrained(folder, runtime="onnx")
    assert onnx.runtime.name == "onnx" and onnx.runtime.student is not None, onnx.runtime.reason
    torch.testing.assert_close(onnx(pattern, student=True, relax=0).latent, got.latent, atol=1e-4, rtol=0)


def test_a_pipeline_without_a_student_says_so(made):
    pipe = DrapePipeline.from_pretrained(made[1], runtime="torch")
    with pytest.raises(ValueError, match="no student"):
        pipe(skirt(), student=True)


def test_a_student_of_another_shape_is_refused(made, tmp_path, capsys):
    from diffgi.models.unet import UNetTiny

    folder = tmp_path / "pipe"
    shutil.copytree(made[1], folder)
    UNetTiny(channels=(8, 8), occ_channels=(4, 4), latent_size=8, cond_size=64,
             groups=4).save_pretrained(tmp_path / "other")
    assert add_main(["--kind", "student", str(tmp_path / "other"), str(folder)]) == 2
    assert "differs from the pipeline's generator" in capsys.readouterr().err
    assert DrapePipeline.from_pretrained(folder, runtime="torch").student is None


def test_missing_targets_are_one_line(tmp_path, capsys):
    assert ts.main([f"data.targets={tmp_path}", f"run.out={tmp_path / 'r'}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("train_student: error:") and "training.student_targets" in err and "\n" not in err


def test_a_student_stored_in_half_precision_loads_as_float32_of_the_rounded_weights(made, tmp_path):
    folder = tmp_path / "pipe"
    shutil.copytree(made[1], folder)
    net = DrapePipeline.from_pretrained(made[1], runtime="torch").generator
    net.save_pretrained(tmp_path / "full")
    assert add_main(["--kind", "student", "--half", str(tmp_path / "full"), str(folder)]) == 0
    stored = load_file(str(folder / "student" / "model.safetensors"))
    assert {v.dtype for v in stored.values()} == {torch.float16}
    size = (folder / "student" / "model.safetensors").stat().st_size
    assert size < 0.55 * (tmp_path / "full" / "model.safetensors").stat().st_size
    student = DrapePipeline.from_pretrained(folder, runtime="torch").student
    for k, v in student.state_dict().items():
        assert v.dtype == torch.float32 and torch.equal(v, net.state_dict()[k].half().float()), k

"""train_generator (label, image, occupancy) and evaluate on a tiny latent cache of five flat garments."""

from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import sys

import pytest
import torch
from gen_fixtures import gen_args, pattern_dataset, tiny_vae

from diffgi.models.dit import ImageDiT, LabelDiT, dit_from_preset
from diffgi.models.unet import UNetTiny
from training import evaluate, latents, train_generator
from training.common.checkpoint import latest_checkpoint, save_checkpoint
from training.common.generation import build_generator, load_generator

pytest.importorskip("tensorboard")
pytest.importorskip("transformers")
from helpers import read_events  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

CLASSES = {"label": LabelDiT, "image": ImageDiT, "occupancy": UNetTiny}


def _read(file, tag):
    acc = EventAccumulator(file, size_guidance={"scalars": 0})
    acc.Reload()
    return acc.Scalars(tag)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One two-step run per task; the first builds the shared cache from the VAE (data.vae)."""
    data, vae = pattern_dataset(tmp_path_factory), tiny_vae(tmp_path_factory)
    root = tmp_path_factory.mktemp("gen_runs")
    cache = root / "cache"
    out = {}
    for task in ("label", "image", "occupancy"):
        extra = [f"data.vae='{vae}'"] if task == "label" else []
        assert train_generator.main(gen_args(task, data, root / task, cache, *extra)) == 0
        out[task] = root / task
    return data, vae, cache, out


@pytest.mark.parametrize("task", ["label", "image", "occupancy"])
def test_two_step_run_writes_loadable_checkpoints_and_events(runs, task):
    data, vae, cache_dir, out = runs
    cache = latents.load_cache(cache_dir)
    ckpt = latest_checkpoint(out[task])
    assert ckpt.name == "step-0000002"
    for part in ("model", "ema"):
        net = CLASSES[task].from_pretrained(ckpt / part).eval()
        x = torch.zeros(2, 4, 8, 8)
        cond = {"label": {"labels": torch.tensor([0, 3])}, "image": {"tokens": torch.ones(2, 17, 32)},
                "occupancy": {"occupancy": torch.zeros(2, 1, 64, 64)}}[task]
        with torch.no_grad():
            assert net(x, torch.full((2,), 0.5), **cond).shape == (2, 4, 8, 8)
    # what a pipeline needs lies beside state.json
    info = json.loads((ckpt / "generator.json").read_text())
    assert info["task"] == task and info["resolution"] == 64 and info["latent_size"] == 8
    assert json.loads((ckpt / "labels.json").read_text()) == {"names": ["skirt", "tee", "trousers"], "null_index": 3}
    assert json.loads((ckpt / "latent_stats.json").read_text()) == cache.meta["stats"]
    gen = load_generator(out[task])
    assert gen.task == task and gen.labels.names == ("skirt", "tee", "trousers")
    assert torch.equal(gen.shift, cache.stats()[0]) and torch.equal(gen.scale, cache.stats()[1])
    if task == "image":
        assert gen.dino.hidden_size == 32 and (out[task] / "dino_tiny" / "model.safetensors").is_file()
    acc = read_events(out[task])
    for tag in ("train/loss", "train/lr", "train/grad_norm"):
        assert [e.step for e in acc.Scalars(tag)] == [1, 2], tag
    assert all(e.value > 0 for e in acc.Scalars("train/loss"))
    images = acc.Tags()["images"]
    gi = acc.Images(next(t for t in images if "geometry_image" in t))[-1]
    normals = acc.Images(next(t for t in images if "normals" in t))[-1]
    if task == "label":  # one row per sample (classes 0 and 1)
        assert (gi.width, gi.height) == (2 * 64, 2 * 64) and (normals.width, normals.height) == (4 * 32, 2 * 32)
    else:  # reconstruction beside / above each of the two samples
        assert (gi.width, gi.height) == (4 * 64, 2 * 64) and (normals.width, normals.height) == (4 * 32, 4 * 32)
    assert any("condition" in t for t in images) == (task == "image")


def test_dit_sizes_replace_the_presets():
    with torch.device("meta"):  # configs only
        net = build_generator("label", "DiT-S/2", 32, 256, 5, sizes={"patch_size": 4, "depth": 0})
        assert net.config == {**dit_from_preset("DiT-S/2", LabelDiT, num_classes=5).config, "patch_size": 4}
        assert build_generator("image", "", 8, 64, 1, cond_dim=32).config["hidden_size"] == 1024  # DiT-L/2
    with pytest.raises(ValueError, match="is a UNet"):
        build_generator("label", "UNet-Tiny", 8, 64, 1)


def test_occupancy_samples_keep_the_pattern(runs):
    """The decoded TSDF is replaced by the condition's exact one: the DMS topology is the pattern's."""
    _, _, cache_dir, out = runs
    cache = latents.load_cache(cache_dir)
    gen = load_generator(out["occupancy"])
    cond_map = cache.tensors["cond"][:2].float()
    cond, uncond = gen.conditions(cond_b1rr=cond_map)
    assert uncond is None and cond["occupancy"].shape == (2, 1, 64, 64)
    z = gen.sample(cond, uncond, [0, 1], steps=2)
    assert z.shape == (2, 4, 8, 8) and torch.equal(z, gen.sample(cond, uncond, [0, 1], steps=2))
    x = gen.decode(z, cond_map)
    assert torch.equal(x[:, 3:4], cond_map)


def test_placement_generator_starts_from_a_tsdf_one(runs, tmp_path, capsys):
    """``tsdf+placement`` widens a trained ``tsdf`` UNet: the new channels start at zero, so it begins as the old."""
    from diffgi.models.conditioning import pattern_condition
    from training.common.generation import init_from

    data, _, cache_dir, out = runs
    cache = latents.load_cache(cache_dir)
    old = load_generator(out["occupancy"])
    net = build_generator("occupancy", "UNet-Test", 8, 64, 3, condition="tsdf+placement")
    with torch.no_grad():
        assert init_from(net, out["occupancy"]) == ["occ_encoder.stem.0.weight"]
    cond_map, place = cache.tensors["cond"][:2].float(), cache.tensors["placement"][:2].float()
    x, t = torch.randn(2, 4, 8, 8), torch.full((2,), 0.3)
    with torch.no_grad():
        want = old.model(x, t, **old.conditions(cond_b1rr=cond_map)[0])
        got = net.eval()(x, t, occupancy=pattern_condition(cond_map, "tsdf+placement", place))
    assert torch.allclose(got, want, atol=1e-6)
    run = tmp_path / "place"
    assert train_generator.main(gen_args("occupancy", data, run, cache_dir, "data.condition='tsdf+placement'",
                                      f"train.init_from='{out['occupancy']}'")) == 0
    assert "widened: occ_encoder.stem.0.weight" in capsys.readouterr().err
    gen = load_generator(run)
    assert gen.condition == "tsdf+placement" and gen.model.config["cond_channels"] == 4
    cond, _ = gen.conditions(cond_b1rr=cond_map, placement_b3rr=place)
    assert cond["occupancy"].shape == (2, 4, 64, 64)
    with pytest.raises(ValueError, match="needs the panels' placement map"):
        gen.conditions(cond_b1rr=cond_map)
    with pytest.raises(ValueError, match="the checkpoint's tensors are not this network's"), torch.no_grad():
        init_from(net, out["label"])
    assert evaluate.main(["--task", "occupancy", str(run), "--data", str(data)]) == 2
    assert "evaluate that with --task drape" in capsys.readouterr().err


def test_a_vae_with_the_same_encoder_may_replace_the_generators_own(runs, tmp_path):
    """A decoder trained on (encoder frozen) keeps the latents: load_generator takes it; another encoder it refuses."""
    from diffgi.models.vae import DiffGIVAE

    _, vae, _, out = runs
    model = DiffGIVAE.from_pretrained(vae)
    with torch.no_grad():
        model.ae.decoder.conv_out.bias.add_(0.1)
    model.save_pretrained(tmp_path / "decoder")
    gen = load_generator(out["occupancy"], vae=tmp_path / "decoder")
    assert torch.equal(gen.vae.ae.decoder.conv_out.bias, model.ae.decoder.conv_out.bias)
    with torch.no_grad():
        model.ae.quant_conv.bias.add_(0.1)
    model.save_pretrained(tmp_path / "encoder")
    with pytest.raises(ValueError, match="nor one with its encoder"):
        load_generator(out["occupancy"], vae=tmp_path / "encoder")


def test_resume_continues_bit_for_bit(runs, tmp_path):
    data, _, cache, _ = runs
    straight, split = tmp_path / "straight", tmp_path / "split"
    more = ("train.steps=4", "log.image_every=100")
    assert train_generator.main(gen_args("image", data, straight, cache, *more)) == 0
    assert train_generator.main(gen_args("image", data, split, cache, *more, "train.stop_at=2")) == 0
    assert latest_checkpoint(split).name == "step-0000002"
    assert train_generator.main(gen_args("image", data, split, cache, *more) + ["--resume"]) == 0
    a = ImageDiT.from_pretrained(latest_checkpoint(straight) / "ema").state_dict()
    b = ImageDiT.from_pretrained(latest_checkpoint(split) / "ema").state_dict()
    assert latest_checkpoint(split).name == "step-0000004"
    assert all(torch.equal(a[k], b[k]) for k in a)
    fresh = ImageDiT.from_pretrained(split / "checkpoints" / "step-0000002" / "model").state_dict()
    assert not all(torch.equal(a[k], v) for k, v in fresh.items())  # it did train on
    loss = [sorted((e.step, e.value) for f in glob.glob(str(r / "tb" / "events.*")) for e in _read(f, "train/loss"))
            for r in (straight, split)]
    assert loss[0] == loss[1] and [s for s, _ in loss[0]] == [1, 2, 3, 4]  # the second session's file continues


def test_latent_noise_zero_trains_on_the_posterior_means(runs, tmp_path, capsys):
    from safetensors.torch import load_file, save_file

    data, _, cache, _ = runs
    wide = tmp_path / "wide"  # the same cache with a far wider posterior
    shutil.copytree(cache, wide)
    t = load_file(str(wide / latents.TENSORS))
    save_file({**t, "logvar": t["logvar"] + 4.0}, str(wide / latents.TENSORS))
    losses = {}
    for name, c, s in (("mean", cache, 0.0), ("mean wide", wide, 0.0), ("sample", cache, 1.0),
                       ("sample wide", wide, 1.0)):
        assert train_generator.main(gen_args("label", data, tmp_path / name, c, f"train.latent_noise={s}")) == 0
        losses[name] = [e.value for e in read_events(tmp_path / name).Scalars("train/loss")]
    assert losses["mean"] == losses["mean wide"]  # the posterior's width never enters
    assert losses["sample"] != losses["sample wide"] and losses["sample"] != losses["mean"]
    capsys.readouterr()
    assert train_generator.main(gen_args("label", data, tmp_path / "bad", cache, "train.latent_noise=2.0")) == 2
    _one_line_error(capsys, "train.latent_noise = 2.0: give a number from 0")


def test_cached_tokens_train_like_tokens_on_the_fly(runs, tmp_path):
    data, _, cache, out = runs
    assert train_generator.main(gen_args("image", data, tmp_path / "r", cache, "data.cache_tokens=true")) == 0
    a = [e.value for e in read_events(out["image"]).Scalars("train/loss")]
    b = [e.value for e in read_events(tmp_path / "r").Scalars("train/loss")]
    assert a[0] == b[0] and a[1] == pytest.approx(b[1], rel=1e-4)  # float16 tokens: not bitwise the same


def test_evaluate_tables(runs, capsys):
    data, _, _, out = runs
    capsys.readouterr()
    common = ["--data", str(data), "--steps", "2", "--samples", "2000"]
    assert evaluate.main(["--task", "occupancy", str(out["occupancy"]), *common]) == 0
    table = capsys.readouterr().out
    assert "| Model | CD (1e-3) | F1 | HD | BCD | #V |" in table and "(test, 2 garments, 2 steps)" in table
    rows = [line.split("|") for line in table.splitlines() if line.startswith("| ")][1:]
    assert float(rows[0][2]) > 0 and rows[0][-2] == rows[1][-2]  # the pattern's TSDF: the ground truth's vertices
    assert evaluate.main(["--task", "image", str(out["image"]), *common]) == 0
    assert "| Model | CD (1e-3) | F1 | HD | BCD | #V |" in capsys.readouterr().out
    assert evaluate.main(["--task", "label", str(out["label"]), *common, "--per-class", "1"]) == 0
    text = capsys.readouterr().out
    assert "| Class | samples | empty | #V | CD-NN (1e-3) | NN same class |" in text
    assert "| skirt | 1.000 |" in text and "| all | 3.000 |" in text and "P-FID/P-KID skipped" in text
    dino = out["image"] / "dino_tiny"
    assert evaluate.main(["--task", "label", str(out["label"]), *common, "--per-class", "1",
                          "--features", str(dino)]) == 0
    assert "FID " in capsys.readouterr().out
    assert evaluate.main(["--task", "label", str(out["occupancy"]), *common]) == 2
    err = capsys.readouterr().err
    assert "a generator of the occupancy task, not label" in err and err.count("\n") == 1


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err
    assert needle in err and err.startswith("train_generator: error:") and err.count("\n") == 1, err


def test_bad_inputs_exit_2(runs, tmp_path, capsys):
    data, vae, cache, out = runs
    capsys.readouterr()
    assert train_generator.main(["--task", "dress", "run.out='x'"]) == 2
    _one_line_error(capsys, "unknown task 'dress'; choose one of label, image, occupancy")
    assert train_generator.main(gen_args("label", data, tmp_path / "r", tmp_path / "none")) == 2
    _one_line_error(capsys, "holds no latent cache; give data.vae=")
    assert train_generator.main(["--task", "image"] + gen_args("label", data, tmp_path / "r", cache)) == 2
    _one_line_error(capsys, "--task image, but")
    assert train_generator.main(gen_args("label", data, tmp_path / "r", cache, "data.variants=3")) == 2
    _one_line_error(capsys, "data.variants = 3 (cache: 2)")
    assert train_generator.main(gen_args("label", data, tmp_path / "r", cache, 'data.held_out=["tee"]')) == 2
    _one_line_error(capsys, "data.held_out = ['tee'] (cache: [])")
    assert train_generator.main(gen_args("occupancy", data, tmp_path / "r", cache, "data.condition='sdf'")) == 2
    _one_line_error(capsys, "data.condition 'sdf'")
    assert train_generator.main(gen_args("image", data, tmp_path / "r", cache, "model.dino_tiny=false")) == 2
    _one_line_error(capsys, "needs model.dino_path")
    assert train_generator.main(gen_args("image", data, tmp_path / "r", cache, "model.encoder='vit'")) == 2
    _one_line_error(capsys, "model.encoder = 'vit': choose 'dino'")
    assert train_generator.main(gen_args("label", data, tmp_path / "r", cache, "model.hidden_size=30")) == 2
    _one_line_error(capsys, "hidden_size 30 must divide by num_heads 2")
    assert train_generator.main(gen_args("occupancy", data, tmp_path / "r", cache, "model.depth=3")) == 2
    _one_line_error(capsys, "model.depth: DiT sizes")
    # resuming with a cache of another vocabulary
    other = tmp_path / "other"
    shutil.copytree(cache, other)
    meta = json.loads((other / "cache.json").read_text())
    meta["labels"] = ["dress", "shirt", "skirt"]
    (other / "cache.json").write_text(json.dumps(meta))
    run = tmp_path / "label"
    shutil.copytree(out["label"], run)
    assert train_generator.main(gen_args("label", data, run, other, "train.steps=3") + ["--resume"]) == 2
    _one_line_error(capsys, "label vocabulary mismatch")
    # a checkpoint extra may not replace the checkpoint's own files
    with pytest.raises(ValueError, match="plain file name"):
        save_checkpoint(tmp_path / "c", 1, torch.nn.Linear(1, 1), None, None, {}, extras={"state.json": "{}"})


def test_torchrun_two_processes_build_the_cache_once(runs, tmp_path):
    data, vae, _, _ = runs
    run = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "training.train_generator", *gen_args("occupancy", data, run, tmp_path / "cache", f"data.vae='{vae}'")]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "2 process(es)" in proc.stderr and latents.has_cache(tmp_path / "cache")
    assert latest_checkpoint(run).name == "step-0000002"
    UNetTiny.from_pretrained(latest_checkpoint(run) / "ema")


def test_export_pipelines(runs, tmp_path, capsys):
    import numpy as np

    from diffgi.garment import templates
    from diffgi.pipeline import LabelPipeline
    from training import export_pipeline

    data, vae, cache_dir, out = runs
    assert export_pipeline.main([str(out["label"]), str(tmp_path / "label"), "--steps", "2", "--guidance", "2"]) == 0
    pipe = LabelPipeline.from_pretrained(tmp_path / "label")
    assert pipe.config.labels == tuple(latents.load_cache(cache_dir).labels) and pipe.config.guidance == 2.0
    a = pipe(pipe.config.labels[0], seed=1, weld_tolerance=0.0)
    assert np.array_equal(a.mesh.verts_v3, pipe(pipe.config.labels[0], seed=1, weld_tolerance=0.0).mesh.verts_v3)
    # the tiny VAE here learned garment-frame positions: a drape pipeline refuses it
    assert export_pipeline.main([str(out["occupancy"]), str(tmp_path / "drape")]) == 2
    assert "data.frame = 'body'" in capsys.readouterr().err and not (tmp_path / "drape").exists()
    # a body-frame VAE (its folder says how it was trained): the occupancy run exports a working DrapePipeline
    import shutil

    from diffgi.pipeline import DrapePipeline

    body_vae = tmp_path / "vae_body"
    shutil.copytree(vae, body_vae)
    (body_vae / "training.json").write_text('{"data": {"frame": "body"}}')
    run = tmp_path / "occ_body"
    assert train_generator.main(gen_args("occupancy", data, run, tmp_path / "cache_body", f"data.vae='{body_vae}'",
                                      "train.steps=1")) == 0
    assert latents.load_cache(tmp_path / "cache_body").meta["frame"] == "body"
    assert export_pipeline.main([str(run), str(tmp_path / "drape"), "--steps", "1", "--relax", "3", "--smooth", "2",
                                 "--relax-rounds", "3", "--relax-inner", "5", "--relax-anchor", "1e-4"]) == 0
    drape = DrapePipeline.from_pretrained(tmp_path / "drape")
    result = drape(templates.make("skirt"), seed=0)
    assert result.mesh.group_names == templates.make("skirt").panel_names and len(result.mesh.faces_f3) > 0
    c = drape.config
    assert (c.relax, c.smooth, c.relax_rounds, c.relax_inner, c.relax_anchor) == (3, 2, 3, 5, 1e-4)
    assert "relax" in result.timings and "smooth" in result.timings


def test_export_shares_one_vae_between_pipelines(runs, tmp_path, capsys):
    """Two pipelines of one VAE ship it once (``--shared-vae``); another VAE there is refused."""
    import numpy as np

    from diffgi.pipeline import LabelPipeline
    from training import export_pipeline

    data, vae, cache_dir, out = runs
    weights, shared = tmp_path / "weights", tmp_path / "weights" / "vae"
    for name in ("a", "b"):
        assert export_pipeline.main([str(out["label"]), str(weights / name), "--steps", "2",
                                     "--shared-vae", str(shared)]) == 0
        assert not (weights / name / "vae").exists()
        assert json.loads((weights / name / "pipeline.json").read_text())["vae"] == "../vae"
    a, b = LabelPipeline.from_pretrained(weights / "a"), LabelPipeline.from_pretrained(weights / "b")
    label = a.config.labels[0]
    assert np.array_equal(a(label, seed=3).mesh.verts_v3, b(label, seed=3).mesh.verts_v3)
    # the same label run written with its own VAE samples the same garment
    assert export_pipeline.main([str(out["label"]), str(tmp_path / "own"), "--steps", "2"]) == 0
    own = LabelPipeline.from_pretrained(tmp_path / "own")
    assert np.array_equal(own(label, seed=3).mesh.verts_v3, a(label, seed=3).mesh.verts_v3)
    # a shared folder holding other weights is never overwritten
    from safetensors.torch import load_file, save_file

    state = load_file(str(shared / "model.safetensors"))
    first = next(iter(state))
    state[first] = state[first] + 1.0
    save_file(state, str(shared / "model.safetensors"))
    assert export_pipeline.main([str(out["label"]), str(weights / "c"), "--shared-vae", str(shared)]) == 2
    assert "holds another VAE" in capsys.readouterr().err and not (weights / "c").exists()
    # inside the pipeline folder is refused too
    assert export_pipeline.main([str(out["label"]), str(weights / "d"), "--shared-vae", str(weights / "d" / "v")]) == 2


def test_label_grid_picture(runs, tmp_path, capsys):
    """The label grid: one row per class, one column per seed; not blank; bad input exits 2."""
    import numpy as np
    from PIL import Image

    from training import export_pipeline, label_grid

    pytest.importorskip("pyvista")
    data, vae, cache_dir, out = runs
    assert export_pipeline.main([str(out["label"]), str(tmp_path / "label"), "--steps", "1"]) == 0
    labels = list(latents.load_cache(cache_dir).labels)[:2]
    png = tmp_path / "grid.png"
    assert label_grid.main([str(tmp_path / "label"), "--per-class", "2", "--labels", *labels, "--out", str(png)]) == 0
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[:2] == (2 * label_grid.CELL_H, 2 * label_grid.CELL_W)
    assert img.reshape(-1, 3).std(axis=0).max() > 20  # pictures, not a blank page
    assert label_grid.main([str(tmp_path / "label"), "--labels", "no-such-class", "--out", str(png)]) == 2
    assert "unknown labels" in capsys.readouterr().err

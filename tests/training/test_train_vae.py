"""train_vae, evaluate --task recon and ablation on the tiny layout and six small skirts."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from diffgi.geometry_image import GeometryImage
from diffgi.models.vae import DiffGIVAE
from training import ablation, evaluate, train_vae
from training.common.checkpoint import latest_checkpoint, trained_data
from training.data import GIDataset, boundary_channel

pytest.importorskip("tensorboard")
from helpers import read_events  # noqa: E402

TINY = "training/configs/vae_tiny.toml"


def _args(data, run, *extra):
    return ["--config", TINY, f"data.root='{data}'", f"run.out='{run}'", *extra]


def test_held_out_tags_make_their_own_split(tmp_path):
    import json

    from training.data import read_split

    garments = [{"index": i, "split": s, "status": "done", "tags": t} for i, (s, t) in
                enumerate([("train", ["top"]), ("train", ["hoodie", "hood"]), ("test", ["dress", "godet"]),
                           ("val", ["skirt"]), ("train", ["jumpsuit", "hood"])])]
    (tmp_path / "manifest.json").write_text(json.dumps({"garments": garments}))
    names = lambda files: [f.parent.name for f in files]  # noqa: E731
    assert names(read_split(tmp_path, "train")) == ["g000000", "g000001", "g000004"]
    assert names(read_split(tmp_path, "train", ("hood",))) == ["g000000"]
    assert names(read_split(tmp_path, "held_out", ("hood", "godet"))) == ["g000001", "g000002", "g000004"]
    assert names(read_split(tmp_path, "test", ("godet",))) == []
    with pytest.raises(ValueError, match="needs the tags"):
        read_split(tmp_path, "held_out")
    # a garment made before a tag existed: its recorded design decides
    old = {"index": 5, "split": "train", "status": "done", "family": "top", "tags": ["top"],
           "design": {"parts": {"sleeves": {"kind": "long", "cuff": 5.0}}}}
    (tmp_path / "manifest.json").write_text(json.dumps({"garments": garments + [old]}))
    assert names(read_split(tmp_path, "held_out", ("cuffs",))) == ["g000005"]


def test_dataset_items(gi_dataset):
    ds = GIDataset(gi_dataset, "train")
    assert len(ds) == 4 and len(GIDataset(gi_dataset, "val")) == 2 and len(GIDataset(gi_dataset, "all")) == 6
    x, ref = ds[0]
    assert x.shape == (4, 64, 64) and torch.equal(x, ref)
    xr, refr = ds[(0, 1)]
    assert torch.equal(refr, torch.rot90(ref, 1, dims=(1, 2)))
    occ = boundary_channel(ref, "occupancy")
    assert set(occ[3].unique().tolist()) == {-1.0, 1.0} and torch.equal(occ[:3], ref[:3])
    assert torch.equal(occ[3] > 0, ref[3] > 0)
    body, _ = GIDataset(gi_dataset, "train", frame="body")[0]
    gi = GeometryImage.load(ds.files[0])
    assert torch.allclose(body[1], torch.from_numpy(gi.position[1]) - 1.0) and torch.equal(body[3], ref[3])
    with pytest.raises(ValueError, match="unknown position frame"):
        GIDataset(gi_dataset, "train", frame="world")
    with pytest.raises(FileNotFoundError, match="no manifest.json"):
        GIDataset(gi_dataset / "garments", "train")
    with pytest.raises(ValueError, match="unknown split"):
        GIDataset(gi_dataset, "dev")


def test_two_step_run_writes_a_loadable_checkpoint_and_events(gi_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert train_vae.main(_args(gi_dataset, run)) == 0
    ckpt = latest_checkpoint(run)
    assert ckpt.name == "step-0000002"
    for part in ("model", "ema"):
        vae = DiffGIVAE.from_pretrained(ckpt / part, layout="tiny")
        with torch.no_grad():
            assert vae.decode(torch.zeros(1, 4, 8, 8)).shape == (1, 4, 64, 64)
    acc = read_events(run)
    scalars = acc.Tags()["scalars"]
    for tag in ("train/total", "train/pos", "train/tsdf", "train/normal", "train/kl", "train/lr", "val/CD_1e-3",
                "val/NC"):
        assert tag in scalars, tag
    assert [e.step for e in acc.Scalars("train/total")] == [1, 2]
    assert all(e.value > 0 for e in acc.Scalars("train/normal"))  # the normal loss was on
    assert 0 < acc.Scalars("val/NC")[-1].value <= 1
    images = acc.Tags()["images"]
    assert any("normals" in t for t in images) and any("geometry_image" in t for t in images)
    pic = acc.Images([t for t in images if "normals" in t][0])[-1]
    assert pic.width == 4 * 32 and pic.height == 2 * 32  # four views, target above prediction


def test_resume_continues_bit_for_bit(gi_dataset, tmp_path):
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert train_vae.main(_args(gi_dataset, straight, "train.steps=4", "log.ckpt_every=2", "log.val_every=100")) == 0
    assert train_vae.main(_args(gi_dataset, split, "train.steps=4", "train.stop_at=2", "log.val_every=100")) == 0
    assert latest_checkpoint(split).name == "step-0000002"
    assert train_vae.main(_args(gi_dataset, split, "train.steps=4", "log.ckpt_every=2", "log.val_every=100",
                                ) + ["--resume"]) == 0
    a = DiffGIVAE.from_pretrained(latest_checkpoint(straight) / "ema").state_dict()
    b = DiffGIVAE.from_pretrained(latest_checkpoint(split) / "ema").state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    fresh = DiffGIVAE.from_pretrained(latest_checkpoint(tmp_path / "split").parent / "step-0000002" / "model")
    assert not all(torch.equal(a[k], v) for k, v in fresh.state_dict().items())  # it did train on


def test_decoder_alone_continues_from_a_checkpoint(gi_dataset, tmp_path):
    """``train.init_from`` + ``train.freeze = 'encoder'``: the encoder (and so every cached latent) stays bit for
    bit the checkpoint's EMA encoder, the decoder trains on."""
    first = tmp_path / "first"
    assert train_vae.main(_args(gi_dataset, first, "log.val_every=100")) == 0
    start = DiffGIVAE.from_pretrained(latest_checkpoint(first) / "ema", layout="tiny").state_dict()
    run = tmp_path / "decoder"
    assert train_vae.main(_args(gi_dataset, run, "log.val_every=100", "train.lr=1e-3",
                                f"train.init_from='{latest_checkpoint(first)}'", "train.freeze='encoder'")) == 0
    for part in ("model", "ema"):
        after = DiffGIVAE.from_pretrained(latest_checkpoint(run) / part, layout="tiny").state_dict()
        enc = [k for k in start if k.startswith(("ae.encoder.", "ae.quant_conv."))]
        assert enc and all(torch.equal(after[k], start[k]) for k in enc)
        assert not all(torch.equal(after[k], start[k]) for k in start if k.startswith("ae.decoder."))
    assert train_vae.main(_args(gi_dataset, tmp_path / "r", "train.freeze='decoder'")) == 2


def test_held_out_garments_are_not_trained_on(gi_dataset, tmp_path, capsys):
    """``data.held_out``: garments with those tags leave the train and val splits of a run."""
    import json

    data = tmp_path / "data"
    data.mkdir()
    (data / "garments").symlink_to(gi_dataset / "garments")
    manifest = json.loads((gi_dataset / "manifest.json").read_text())
    for e in manifest["garments"]:
        e["tags"] = ["skirt", "cutout"] if e["index"] % 2 == 0 else ["skirt"]
    (data / "manifest.json").write_text(json.dumps(manifest))
    capsys.readouterr()
    assert train_vae.main(_args(data, tmp_path / "run", 'data.held_out=["cutout"]')) == 0
    assert "tsdf, 2 train garments" in capsys.readouterr().err
    assert train_vae.main(_args(data, tmp_path / "r2", 'data.held_out=["skirt"]')) == 2
    assert "the train split is empty" in capsys.readouterr().err


def test_bf16_run(gi_dataset, tmp_path):
    run = tmp_path / "bf16"
    assert train_vae.main(_args(gi_dataset, run, "train.precision='bf16'", "log.val_every=100")) == 0
    acc = read_events(run)
    assert all(0 < e.value < 10 for e in acc.Scalars("train/total"))
    vae = DiffGIVAE.from_pretrained(latest_checkpoint(run) / "model", layout="tiny")  # same weight names
    out = vae.decode(torch.zeros(1, 4, 8, 8))
    assert out.dtype == torch.float32


def test_bad_settings_exit_2(gi_dataset, tmp_path, capsys):
    assert train_vae.main(_args(gi_dataset, tmp_path / "r", "train.stpes=3")) == 2
    assert "unknown config key 'train.stpes'" in capsys.readouterr().err
    assert train_vae.main(_args(tmp_path / "nowhere", tmp_path / "r")) == 2
    assert "no manifest.json" in capsys.readouterr().err
    assert train_vae.main(_args(gi_dataset, tmp_path / "r", "model.layout='huge'")) == 2
    assert "model.layout 'huge'" in capsys.readouterr().err
    assert train_vae.main(_args(gi_dataset, tmp_path / "r", "train.precision='fp8'")) == 2
    assert "train.precision 'fp8'" in capsys.readouterr().err
    # resuming a run with a checkpoint of another layout
    run = tmp_path / "r2"
    assert train_vae.main(_args(gi_dataset, run, "train.steps=1", "log.val_every=100")) == 0
    assert train_vae.main(_args(gi_dataset, run, "model.layout='small'") + ["--resume"]) == 2
    assert "do not fit" in capsys.readouterr().err


def test_evaluate_and_ablation_tables(gi_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert train_vae.main(_args(gi_dataset, run, "train.steps=1", "log.val_every=100")) == 0
    capsys.readouterr()
    assert evaluate.main(["--task", "recon", str(run), "--data", str(gi_dataset), "--split", "val",
                          "--samples", "3000", "--out", str(tmp_path / "t.md")]) == 0
    table = capsys.readouterr().out
    assert "| Model | CD (1e-3) | EMD | JSD (1e-3) | NC |" in table and "paper, GarmageSet" in table
    assert (tmp_path / "t.md").read_text().strip() == table.strip()
    assert evaluate.main(["--task", "recon", str(tmp_path / "none"), "--data", str(gi_dataset)]) == 2

    out = tmp_path / "abl"
    assert ablation.main(["--config", TINY, "--out", str(out), "--split", "val", "--samples", "3000",
                          f"data.root='{gi_dataset}'"]) == 0
    text = capsys.readouterr().out
    for name in ablation.VARIANTS:
        assert f"| {name} (2 steps) |" in text and f"| paper: {name} |" in text
        ckpt = latest_checkpoint(out / name)
        assert ckpt.name == "step-0000002"
        DiffGIVAE.from_pretrained(ckpt / "ema")
        assert read_events(out / name).Tags()["scalars"]
    assert (out / "ablation.md").is_file()
    # the occupancy variants trained on +-1 boundary channels and without the normal term where asked
    assert read_events(out / "occ").Scalars("train/normal")[-1].value == 0
    assert read_events(out / "occ+normal").Scalars("train/normal")[-1].value > 0
    assert trained_data(latest_checkpoint(out / "occ") / "ema", "boundary") == "occupancy"
    assert trained_data(latest_checkpoint(out / "occ") / "ema", "frame") == "garment"


def test_torchrun_two_processes(gi_dataset, tmp_path):
    run = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "training.train_vae", *_args(gi_dataset, run, "train.steps=2", "log.val_every=100")]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "2 process(es)" in proc.stderr
    assert latest_checkpoint(run).name == "step-0000002"
    DiffGIVAE.from_pretrained(latest_checkpoint(run) / "model", layout="tiny")


def test_target_normals_are_kept_and_match_fresh_renders(gi_dataset):
    from diffgi.models.vae_loss import target_normals

    ds = GIDataset(gi_dataset, "train", with_keys=True)
    items = [ds[(0, 1)], ds[(1, 0)]]
    ref = torch.stack([r for _, r, _ in items])
    keys = torch.stack([k for _, _, k in items])
    assert keys.tolist() == [[0, 1], [1, 0]]
    cache = train_vae.TargetNormals(32)
    first = cache(keys, ref)
    fresh = target_normals(ref, 32)
    assert all((a.float() - b).abs().max() < 1e-3 for a, b in zip(first, fresh, strict=True))
    assert len(cache.maps) == 2
    again = cache(keys, ref * 0)  # served from the cache, not rendered from these (blank) images
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))

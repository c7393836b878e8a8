"""The preview decoder's targets and its training: what the targets hold, resuming, and a loss that falls."""

from __future__ import annotations

import pytest
import torch
from gen_fixtures import pattern_dataset, tiny_drape_pipeline, tiny_vae
from safetensors.torch import load_file

from diffgi.models.preview_decoder import PreviewDecoder
from diffgi.pipeline import DrapePipeline
from diffgi.plan_ahead import downsample
from training import latents, preview_targets
from training import train_preview_decoder as tpd
from training.common.config import load_config


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A latent cache of the tiny dataset, the tiny 64-px pipeline and the targets made from them."""
    data, vae = pattern_dataset(tmp_path_factory), tiny_vae(tmp_path_factory)
    root = tmp_path_factory.mktemp("preview")
    cache = latents.build_cache(data, vae, root / "cache", "train", variants=2, seed=1, image_size=32, batch=4,
                                progress=False)
    pipe = tiny_drape_pipeline(tmp_path_factory, 64)
    assert preview_targets.main(["--cache", str(cache), "--pipeline", str(pipe), "--out", str(root / "t")]) == 0
    return cache, pipe, root / "t"


def _config(made, out, **train) -> dict:
    cache, _, targets = made
    overrides = [f"data.targets={targets}", f"data.cache={cache}", f"run.out={out}", "run.threads=1",
                 "model.widths=[8, 8, 16]", "model.groups=4", "log.every=5", "log.val_every=10", "log.ckpt_every=10",
                 "train.warmup=5"] + [f"train.{k}={v}" for k, v in train.items()]
    return load_config(tpd.DEFAULTS, None, overrides)


def test_the_targets_are_the_decoders_positions_averaged_two_by_two(made, capsys):
    cache, pipe_dir, targets = made
    t = load_file(str(targets / "targets-00000.safetensors"))
    n = len(latents.load_cache(cache))
    assert t["rows"].tolist() == list(range(n))
    assert tuple(t["mean"].shape) == (n, 3, 32, 32) == tuple(t["gen"].shape)
    pipe = DrapePipeline.from_pretrained(pipe_dir, runtime="torch")
    for kind in ("mean", "gen"):
        want = downsample(pipe._decode(t[f"z_{kind}"][1:2])[:3].numpy(), 32)
        torch.testing.assert_close(t[kind][1].float(), torch.from_numpy(want), atol=2e-3, rtol=1e-3)
    assert not torch.equal(t["z_mean"], t["z_gen"])
    # made again: every chunk is there, nothing is redone
    before = (targets / "targets-00000.safetensors").stat().st_mtime_ns
    assert preview_targets.main(["--cache", str(cache), "--pipeline", str(pipe_dir), "--out", str(targets)]) == 0
    assert (targets / "targets-00000.safetensors").stat().st_mtime_ns == before
    capsys.readouterr()
    assert preview_targets.main(["--cache", str(cache), "--out", str(targets), "--shard", "2/2"]) == 2
    assert capsys.readouterr().err.strip().startswith("preview_targets: error: --shard '2/2'")


def test_training_lowers_the_loss_writes_the_preview_and_resumes_exactly(made, tmp_path):
    pairs = tpd.load_pairs(made[2], made[0], 2)
    assert pairs["mask"].any() and not pairs["mask"].all()
    cfg = _config(made, tmp_path / "run", steps=40, lr=1e-2, ema_decay=0.5)
    tpd.train(cfg)
    trained = PreviewDecoder.from_pretrained(tmp_path / "run" / "preview").eval()
    torch.manual_seed(cfg["run"]["seed"])
    fresh = PreviewDecoder([8, 8, 16], 1, 4).eval()  # the run's initial weights

    seen = pairs["garment"] % cfg["data"]["val_every"] != 0

    def loss(net):
        with torch.no_grad():
            return float(tpd.preview_loss(net(pairs["z"][seen]), pairs["x"][seen], pairs["mask"][seen], 0.02,
                                          1.0)["pos"])

    assert loss(trained) < 0.75 * loss(fresh), (loss(trained), loss(fresh))
    # stopped at step 20 and resumed: the same weights as the run that went through
    tpd.train(_config(made, tmp_path / "sliced", steps=40, lr=1e-2, ema_decay=0.5, stop_at=20))
    assert not (tmp_path / "sliced" / "preview").exists()
    tpd.train(_config(made, tmp_path / "sliced", steps=40, lr=1e-2, ema_decay=0.5), resume=True)
    again = PreviewDecoder.from_pretrained(tmp_path / "sliced" / "preview")
    for (k, a), b in zip(trained.state_dict().items(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b), k


def test_missing_targets_are_one_line(tmp_path, capsys):
    assert tpd.main([f"data.targets={tmp_path}", f"run.out={tmp_path / 'r'}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("train_preview_decoder: error:") and "training.preview_targets" in err and "\n" not in err


def test_a_trained_decoder_is_added_to_a_pipeline_folder(made, tmp_path, capsys):
    import shutil

    from training.add_preview import main as add_main

    _, pipe_dir, _ = made
    folder = tmp_path / "pipe"
    shutil.copytree(pipe_dir, folder)
    torch.manual_seed(0)
    PreviewDecoder([8, 8, 16], groups=4).save_pretrained(tmp_path / "good")
    PreviewDecoder([8, 16], groups=4).save_pretrained(tmp_path / "half")  # to 16^2, not 32^2
    assert add_main([str(tmp_path / "half"), str(folder)]) == 2
    assert "needs 4 channels to 32^2" in capsys.readouterr().err
    assert DrapePipeline.from_pretrained(folder, runtime="torch").preview is None  # the folder untouched
    assert add_main([str(tmp_path / "good"), str(folder)]) == 0
    pipe = DrapePipeline.from_pretrained(folder, runtime="torch")
    assert pipe.preview is not None and pipe.config.preview == "preview"
    assert add_main([str(tmp_path / "nothing"), str(folder)]) == 2

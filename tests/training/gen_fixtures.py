"""Helpers for the generator tests: a tiny dataset WITH pattern.json + drape.obj (flat panels, no physics).

The fixtures are built once per test session (memoised on pytest's base temp folder) and shared by
``test_latents.py`` and ``test_train_generator.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

from diffgi.garment import templates
from diffgi.garment.drape_gi import drape_to_gi
from diffgi.garment.io.native import save_pattern
from diffgi.garment.layout import flat_mesh
from diffgi.models.vae import DiffGIVAE
from diffgi.obj_io import write_obj

# (family, split, template seed): three train garments of two families, two held out
GARMENTS = (("skirt", "train", 1), ("tee", "train", 2), ("skirt", "train", 3), ("skirt", "test", 4),
            ("trousers", "test", 5))
_MEMO: dict[tuple[str, str], Path] = {}


def write_pattern_dataset(root: Path, resolution: int = 64) -> Path:
    """``root/manifest.json`` + ``garments/gNNNNNN/{pattern.json, drape.obj, gi.exr}`` in make_dataset's layout."""
    entries = []
    for i, (family, split, seed) in enumerate(GARMENTS):
        pattern = templates.sample(seed=seed, family=family)[3]
        mesh = flat_mesh(pattern, max_area=20.0)
        folder = root / "garments" / f"g{i:06d}"
        folder.mkdir(parents=True)
        save_pattern(folder / "pattern.json", pattern)
        write_obj(folder / "drape.obj", mesh)
        drape_to_gi(mesh, pattern, resolution, 4 * resolution).save(folder / "gi.exr")
        entries.append({"index": i, "seed": seed, "split": split, "family": family, "status": "done",
                        "tags": [family]})
    entries.append({"index": len(GARMENTS), "seed": 99, "split": "train", "family": "dress", "status": "failed"})
    (root / "manifest.json").write_text(json.dumps({"seed": 0, "garments": entries}))
    return root


def _memo(factory, name: str, make) -> Path:
    key = (str(factory.getbasetemp()), name)
    if key not in _MEMO:
        _MEMO[key] = make(factory.mktemp(name))
    return _MEMO[key]


def pattern_dataset(factory) -> Path:
    """The session's dataset folder (``factory`` is pytest's ``tmp_path_factory``)."""
    return _memo(factory, "gen_dataset", write_pattern_dataset)


def tiny_vae(factory) -> Path:
    """A randomly initialised tiny DiffGI-VAE model folder (seeded)."""
    import torch

    def make(folder: Path) -> Path:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            DiffGIVAE("tiny").save_pretrained(folder / "vae")
        return folder / "vae"

    return _memo(factory, "gen_vae", make)


def tiny_drape_pipeline(factory, resolution: int = 64) -> Path:
    """A randomly initialised (seeded) ``resolution``-px occupancy DrapePipeline folder: the tiny VAE and UNet-Test."""
    import torch

    from diffgi.models.unet import unet_from_preset
    from diffgi.pipeline import DrapePipeline, PipelineConfig

    def make(folder: Path) -> Path:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            pipe = DrapePipeline(DiffGIVAE("tiny"),
                                 unet_from_preset("UNet-Test", latent_size=resolution // 8, cond_size=resolution),
                                 PipelineConfig(task="occupancy", steps=2, resolution=resolution))
        pipe.save_pretrained(folder / "pipe")
        return folder / "pipe"

    return _memo(factory, f"drape_pipe_{resolution}", make)


def gen_args(task: str, data, run, cache, *extra: str) -> list[str]:
    """train_generator's arguments for a tiny ``task`` run (``training/configs/gen_TASK_tiny.toml``) on ``data``."""
    return ["--config", f"training/configs/gen_{task}_tiny.toml", f"data.root='{data}'", f"run.out='{run}'",
            f"data.cache='{cache}'", *extra]

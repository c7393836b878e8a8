"""A small geometry-image dataset (skirts of several shapes, 64^2) in make_dataset's layout, no physics needed."""

from __future__ import annotations

import json

import pytest

from diffgi.convert import mesh_to_gi
from diffgi.shapes import skirt_mesh

SPLITS = ("train", "train", "train", "train", "val", "val")


def write_gi_dataset(root, resolution: int = 64) -> None:
    """Six skirts (four train, two val) as ``garments/gNNNNNN/gi.exr`` with a ``manifest.json``."""
    garments = []
    for i, split in enumerate(SPLITS):
        mesh = skirt_mesh(waist=62.0 + 6 * i, hem=95.0 + 8 * i, length=50.0 + 4 * i, max_area=20.0,
                          wrinkle=1.0 + 0.3 * i, cutout=i % 2 == 0)
        folder = root / "garments" / f"g{i:06d}"
        folder.mkdir(parents=True)
        mesh_to_gi(mesh, resolution=resolution, base_resolution=4 * resolution).save(folder / "gi.exr")
        garments.append({"index": i, "seed": i, "split": split, "family": "skirt", "status": "done"})
    (root / "manifest.json").write_text(json.dumps({"seed": 0, "garments": garments}))


@pytest.fixture(scope="session")
def gi_dataset(tmp_path_factory):
    """The folder of the small dataset."""
    root = tmp_path_factory.mktemp("gi_dataset")
    write_gi_dataset(root)
    return root

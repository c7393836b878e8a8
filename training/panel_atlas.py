"""Write the panel atlas and the garment regions of a label or image pipeline: where each class's panels sit on the
body, and where its cloth lies.

    python -m training.panel_atlas resources/weights/label --data data/designs --held-out outfit

For every finished garment of the split (``--split``, default train; without the garments of ``--held-out``), the
centre of each chart of its geometry image (metres, the body frame) and its share of the chart pixels, averaged per
family and panel name, with the share of the family's garments that have that panel: ``FOLDER/panels.json``
(:class:`diffgi.panel_names.PanelAtlas`), which names the charts of the pipeline's garments after those panels; and
per family, the share of its garments with cloth in each 5 cm voxel of the body frame (their charts' pixels):
``FOLDER/regions.safetensors`` (:class:`diffgi.garment_regions.GarmentRegions`), the shape test of the pipeline's
garments. Both written atomically.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from diffgi.atomic import write_text_atomic
from diffgi.garment_regions import REGIONS, GarmentRegions
from diffgi.geometry_image import GeometryImage
from diffgi.panel_names import ATLAS, PanelAtlas, PanelPlace, chart_centers
from training.data import garment_folder, in_split, split_tags


def build_atlas(data: str | Path, split: str = "train", held_out: tuple[str, ...] = (),
                progress: bool = True) -> PanelAtlas:
    """The atlas of the split's garments (see the module docstring)."""
    return build_atlas_and_regions(data, split, held_out, progress)[0]


def build_atlas_and_regions(data: str | Path, split: str = "train", held_out: tuple[str, ...] = (),
                            progress: bool = True) -> tuple[PanelAtlas, GarmentRegions]:
    """The atlas and the garment regions of the split's garments, from one pass over them (module docstring).

    Raises:
        FileNotFoundError: no ``manifest.json``, or a finished garment without ``gi.exr``.
        ValueError: a split without finished garments.
    """
    from training.latents import DEFAULT_FAMILY

    root = Path(data)
    manifest = root / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"{root}: no manifest.json; give the dataset folder")
    entries = [e for e in json.loads(manifest.read_text())["garments"]
               if e.get("status") == "done" and in_split(e, split, held_out)]
    if not entries:
        raise ValueError(f"{root}: the {split!r} split has no finished garments")
    sums: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(lambda: [np.zeros(3), 0.0, 0]))
    garments: dict[str, int] = defaultdict(int)
    surfaces: list[tuple[str, np.ndarray]] = []
    for entry in tqdm(entries, desc="panel atlas", unit="garment", disable=not progress):
        path = garment_folder(root, entry) / "gi.exr"
        if not path.is_file():
            raise FileNotFoundError(f"{path.parent}: no gi.exr; the manifest says the garment is done")
        gi = GeometryImage.load(path)
        family = entry.get("family", DEFAULT_FAMILY)
        garments[family] += 1
        names = gi.meta.chart_names
        centers, shares = chart_centers(gi.position, gi.chart, len(names))
        surfaces.append((family, gi.position[:, gi.chart >= 0].T))
        for name, c, s in zip(names, centers, shares, strict=True):
            if s > 0:
                acc = sums[family][name]
                acc[0] += c
                acc[1] += float(s)
                acc[2] += 1
    classes = {}
    for family in sorted(sums):
        places = [PanelPlace(name, tuple(float(x) for x in acc[0] / acc[2]), acc[1] / acc[2], acc[2] / garments[family])
                  for name, acc in sums[family].items()]
        classes[family] = tuple(sorted(places, key=lambda p: -p.seen * p.share))
    return PanelAtlas(classes), GarmentRegions.build(surfaces)


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="panel_atlas", description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the label or image pipeline folder to write panels.json into")
    parser.add_argument("--data", type=Path, required=True, help="the dataset folder (with manifest.json)")
    parser.add_argument("--split", default="train", choices=["train", "val", "test", "all"])
    parser.add_argument("--held-out", default="", metavar="TAGS", help="comma-separated tags left out, e.g. outfit")
    args = parser.parse_args(argv)
    try:
        if not (args.folder / "pipeline.json").is_file():
            raise FileNotFoundError(f"{args.folder}: no pipeline.json; give a label or image pipeline folder")
        atlas, regions = build_atlas_and_regions(args.data, args.split, split_tags(args.held_out))
    except (ValueError, FileNotFoundError) as exc:
        print(f"panel_atlas: error: {exc}", file=sys.stderr)
        return 2
    write_text_atomic(args.folder / ATLAS, atlas.to_json())
    regions.save(args.folder)
    counts = ", ".join(f"{k} {len(v)}" for k, v in atlas.classes.items())
    print(f"panel_atlas: panels per class: {counts} -> {args.folder / ATLAS}; regions of {len(regions.classes)} "
          f"classes on a {'x'.join(map(str, regions.shape))} grid of {regions.voxel * 100:.0f} cm -> "
          f"{args.folder / REGIONS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

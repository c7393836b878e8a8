"""A grid of kept drapes across the design families (front and side of each), from a dataset folder.

    python -m training.design_grid --data out/designs --out docs/designs.png [--per-family 4] [--start 368]

Rows are families, in :data:`diffgi.garment.designs.FAMILIES` order; each row shows the first kept garments of
the family (by index, from ``--start``), each on the mannequin of its own body, front then side. The title of a
cell names the garment and its distinctive parts (its manifest tags).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from training.drape_pictures import render
from training.make_dataset import dataset_manifest, design_tags

CELL = (240, 360)
# whole figures, feet included: further back and lower than the drape pictures' cameras
FRONT = [(0.0, 0.95, 3.4), (0.0, 0.88, 0.0), (0.0, 1.0, 0.0)]
SIDE = [(3.4, 0.95, 0.7), (0.0, 0.88, 0.0), (0.0, 1.0, 0.0)]


def grid(data: Path, per_family: int = 4, start: int = 0) -> tuple[np.ndarray, list[list[str]]]:
    """``(image (H, W, 3) uint8, titles per row)`` of the kept drapes of ``data`` (garments ``start`` on)."""
    from tqdm import tqdm

    from diffgi.garment.body import mannequin
    from diffgi.garment.designs import FAMILIES
    from diffgi.garment.templates import Body
    from diffgi.obj_io import read_obj

    manifest = dataset_manifest(data)
    kept = [g for g in manifest["garments"] if g["status"] == "done" and "design" in g and g["index"] >= start]
    rows, titles = [], []
    picks = [(f, [g for g in kept if g["family"] == f][:per_family]) for f in FAMILIES]
    total = sum(len(p) for _, p in picks)
    if not total:
        raise ValueError(f"{data}: no kept garments of the design space")
    bar = tqdm(total=total, desc="pictures", unit="garment")
    blank = np.full((CELL[1], CELL[0], 3), 255, np.uint8)
    for _, garments in picks:
        cells, names = [], []
        for g in garments:
            mesh = read_obj(data / "garments" / f"g{g['index']:06d}" / "drape.obj")
            body = mannequin(Body(**g["design"]["body"]))
            for camera in (FRONT, SIDE):
                cells.append(render(mesh, body, mesh.group_names, CELL, camera))
            names.append(f"g{g['index']}: " + ", ".join(design_tags(g["family"], g["design"])))
            bar.update(1)
        cells += [blank] * (2 * per_family - len(cells))
        rows.append(np.concatenate(cells, axis=1))
        titles.append(names)
    bar.close()
    return np.concatenate(rows, axis=0), titles


def main(argv: list[str] | None = None) -> int:
    """Draw the grid; returns the exit code."""
    parser = argparse.ArgumentParser(prog="design_grid", description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (manifest.json, garments/)")
    parser.add_argument("--out", type=Path, default=Path("docs/designs.png"))
    parser.add_argument("--per-family", type=int, default=4)
    parser.add_argument("--start", type=int, default=0, help="the first garment index shown (e.g. a newer range)")
    args = parser.parse_args(argv)
    try:
        image, titles = grid(args.data, args.per_family, args.start)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"design_grid: error: {exc}", file=sys.stderr)
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from diffgi.atomic import atomic_path

    h, w = image.shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(image)
    ax.set_axis_off()
    for r, names in enumerate(titles):
        for c, name in enumerate(names):
            ax.text(c * 2 * CELL[0] + 4, r * CELL[1] + 14, name, fontsize=7)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    print(f"wrote {args.out} ({sum(len(t) for t in titles)} garments)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

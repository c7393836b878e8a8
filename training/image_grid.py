"""A grid picture of image-to-3D: the input views, the garments generated from them and the ground truth.

    python -m training.image_grid resources/weights/image --data data/designs --held-out outfit \\
        --out docs/image-samples.png

One row per garment: ``--count`` garments of ``--split`` (one family after another) and ``--held-out-count`` of the
held-out families. Columns: the front normal map the pipeline is given (as training rendered it,
:func:`training.free_eval.front_view`), the garment generated from it, the photo-like render of the same view, the
garment generated from that, and the garment's own geometry image (its DMS mesh), all on the garment's own body,
rendered with pyvista off screen from the front, one colour per panel name (a generated chart takes the colour of
the panel it is named after). Each generated cell's title says whether the sample is a whole garment of the class it
was named after or what is wrong with it (:meth:`diffgi.free_pipelines.ImagePipeline.verdict`)
and its CD (x1e-3) to the ground truth.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

CELL_W, CELL_H, DPI = 220, 300, 100


def _pick(entries: list[dict], count: int) -> list[dict]:
    """``count`` entries, one family after another (round robin in the split's order)."""
    by: dict[str, list[dict]] = {}
    for e in entries:
        by.setdefault(e.get("family", ""), []).append(e)
    out, k = [], 0
    while len(out) < min(count, len(entries)):
        for fam in sorted(by):
            if k < len(by[fam]) and len(out) < count:
                out.append(by[fam][k])
        k += 1
    return out


def make_grid(pipeline: str | Path, data: str | Path, out: str | Path, split: str = "test",
              held_out: tuple[str, ...] = (), count: int = 6, held_out_count: int = 2, seed: int = 0,
              progress: bool = True) -> Path:
    """Write the grid PNG (atomically) to ``out``; returns ``out``.

    Raises:
        FileNotFoundError: no pipeline or dataset there.
        ValueError: nothing to show.
    """
    import numpy as np
    from matplotlib.figure import Figure
    from tqdm import tqdm

    from diffgi.garment.io.native import load_pattern
    from diffgi.geometry_image import GeometryImage
    from diffgi.pipeline import ImagePipeline
    from training.data import garment_folder
    from training.drape_pictures import _body, render, save_png
    from training.free_eval import _dms, _garments, _scores, front_view

    data = Path(data)
    pipe = ImagePipeline.from_pretrained(pipeline)
    size = pipe.image_size
    rows = _pick(_garments(data, split, held_out), count)
    if held_out:
        rows += _pick(_garments(data, split, held_out, only_held_out=True), held_out_count)
    if not rows:
        raise ValueError(f"{data}: no garments to show in the {split!r} split")
    titles = ("normal map (input)", "generated", "photo-like (input)", "generated", "ground truth")
    fig = Figure(figsize=(len(titles) * CELL_W / DPI, len(rows) * CELL_H / DPI), dpi=DPI)
    axes = fig.subplots(len(rows), len(titles), squeeze=False)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.97, wspace=0.02, hspace=0.12)
    for r, e in enumerate(tqdm(rows, desc="image to 3D", unit="garment", disable=not progress)):
        folder = garment_folder(data, e)
        gi = GeometryImage.load(folder / "gi.exr")
        pattern = load_pattern(folder / "pattern.json") if (folder / "pattern.json").is_file() else None
        body = _body(e, pattern)
        names = list(gi.meta.chart_names)
        truth = _dms(gi)
        cells = []
        for photo in (False, True):
            image = front_view(gi, size, photo, e["position"])
            result = pipe(image, seed=seed + e["position"])
            cd = _scores(result.mesh, truth, 20_000)["CD (1e-3)"]
            label = f"{pipe.verdict(result)}, CD {cd:.1f}"
            cells += [(image, "input"), (render(result.mesh, body, names, (CELL_W, CELL_H)), label)]
        truth_mesh = truth.to_uvmesh(names)
        cells.append((render(truth_mesh, body, names, (CELL_W, CELL_H)), f"{e.get('family', '')} "
                      f"{'(held out)' if r >= count else ''}"))
        for k, (picture, text) in enumerate(cells):
            ax = axes[r, k]
            ax.imshow(np.asarray(picture))
            ax.set_axis_off()
            ax.set_title(textwrap.fill(f"{titles[k]}: {text}" if text != "input" else titles[k], 40), fontsize=6)
    return save_png(fig, out, DPI)


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    from training.data import split_tags

    parser = argparse.ArgumentParser(prog="image_grid", description=__doc__.splitlines()[0])
    parser.add_argument("pipeline", type=Path, help="an ImagePipeline folder")
    parser.add_argument("--data", type=Path, required=True, help="the dataset folder (with manifest.json)")
    parser.add_argument("--split", default="test", choices=["train", "val", "test"])
    parser.add_argument("--held-out", default="", metavar="TAGS", help="also show garments of these families")
    parser.add_argument("--count", type=int, default=6, help="garments of the split")
    parser.add_argument("--held-out-count", type=int, default=2, help="garments of the held-out families")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/image-samples.png"))
    args = parser.parse_args(argv)
    try:
        out = make_grid(args.pipeline, args.data, args.out, args.split, split_tags(args.held_out), args.count,
                        args.held_out_count, args.seed)
    except (ValueError, FileNotFoundError) as exc:
        print(f"image_grid: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

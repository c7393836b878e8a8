"""Drape the five templates and the GarmentCode shirt from their own placements, each on the realistic mannequin
of the body it was drafted for, and save a picture and a table of them.

    python -m training.drape_gallery --out docs/drapes.png

The templates go on ``Body()``; the GarmentCode shirt (when ../shared/fixtures
is present) on GarmentCode's average body. Prints per garment the mean and largest seam gap,
how many vertices the solver left inside the body (moved out afterwards) and
how deep, and the garment's height range; renders front and side views
(pyvista, off screen).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from diffgi.garment import templates as T
from diffgi.garment.body import mannequin
from diffgi.garment.drape import DrapeError, drape, signed_distance_to_body

REPO = Path(__file__).resolve().parents[1]


def _patterns():
    """``(name, pattern, body measurements)``."""
    out = [(f, T.make(f), T.Body()) for f in T.FAMILIES]
    spec = REPO.parent / "shared" / "fixtures" / "garmentcode" / "shirt_mean_specification.json"
    if spec.is_file():
        from diffgi.garment.body import average_measurements
        from diffgi.garment.io.garmentcode import load_garmentcode

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(("GarmentCode shirt", load_garmentcode(spec), average_measurements()))
    return out


def main(argv: list[str] | None = None) -> int:
    """Drape, report, render; returns the exit code."""
    parser = argparse.ArgumentParser(prog="drape_gallery", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/drapes.png"))
    args = parser.parse_args(argv)
    import pyvista as pv

    from diffgi.atomic import atomic_path

    results = []
    for name, pattern, measurements in _patterns():
        body = mannequin(measurements)
        try:
            r = drape(pattern, body)
        except DrapeError as exc:
            print(f"drape_gallery: error: {exc}", file=sys.stderr)
            return 2
        gap = r.seam_gap * 1000
        sd = signed_distance_to_body(r.verts_v3, body) * 1000
        lo, hi = r.verts_v3[:, 1].min(), r.verts_v3[:, 1].max()
        print(f"{name:18s} {r.stats['particles']:5d} particles {r.stats['total_s']:5.1f} s  seam gap mean "
              f"{gap.mean():4.1f} max {gap.max():5.1f} mm  left inside {r.stats['pushed_out']:3d} "
              f"(deepest {r.stats['deepest_before_m'] * 1000:4.1f} mm)  now min distance {sd.min():4.1f} mm  "
              f"height {lo:.2f}-{hi:.2f} m")
        results.append((name, r, body))

    def poly(v, f):
        return pv.PolyData(v, np.c_[np.full(len(f), 3), f].ravel())

    plotter = pv.Plotter(off_screen=True, window_size=(420 * len(results), 900), shape=(2, len(results)))
    for i, (name, r, body) in enumerate(results):
        cloth = poly(r.verts_v3, r.faces_f3)
        cloth.cell_data["panel"] = r.panel_v[r.faces_f3[:, 0]]
        for j, cam in enumerate(([(0, 1.1, 2.7), (0, 1.0, 0), (0, 1, 0)], [(2.7, 1.1, 0.6), (0, 1.0, 0), (0, 1, 0)])):
            plotter.subplot(j, i)
            if j == 0:
                plotter.add_text(name, font_size=11)
            plotter.add_mesh(poly(body.verts_v3, body.faces_f3), color="wheat")
            plotter.add_mesh(cloth, scalars="panel", cmap="tab10", show_scalar_bar=False, smooth_shading=True)
            plotter.camera_position = cam
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        plotter.screenshot(str(tmp))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

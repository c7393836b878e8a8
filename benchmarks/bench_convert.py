"""Mesh -> DiffGI conversion time on this machine, against one scipy EDT of the same mask.

    python benchmarks/bench_convert.py [--faces 50000] [--repeats 10]

Converts a ~50K-face two-chart skirt (folds, a cut-out) to a 256^2 geometry
image with both TSDF methods and prints the median and best wall time, the
per-stage breakdown of the median run, and the ratio to one
``scipy.ndimage.distance_transform_edt`` of the same 1024^2 chart mask timed
in the same run (the reference). Target: <= 0.1 s per mesh on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import time

from _timing import median_ms
from scipy import ndimage

from diffgi.charts import layout_mesh_charts, mesh_charts
from diffgi.convert import layout_triangles, mesh_to_gi
from diffgi.raster import rasterize
from diffgi.shapes import skirt_mesh


def _mesh_with_faces(target: int):
    """A skirt whose triangle count is within 5% of ``target``."""
    area = 0.2 * 43_000 / target
    for _ in range(6):
        mesh = skirt_mesh(max_area=area)
        n = len(mesh.faces_f3)
        if abs(n - target) <= 0.05 * target:
            return mesh
        area *= n / target
    return mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--faces", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--resolution", type=int, default=256)
    args = parser.parse_args()

    mesh = _mesh_with_faces(args.faces)
    m, fc, names = mesh_charts(mesh)
    layout = layout_mesh_charts(m, fc, names, 1024, 4.0 * 1024 / args.resolution)
    mask = rasterize(layout_triangles(m, fc, layout), 1024)[0] >= 0
    edt = median_ms(lambda: ndimage.distance_transform_edt(mask), args.repeats) / 1e3

    print(f"mesh: {len(mesh.faces_f3)} faces, {len(names)} charts, fill {layout.fill_ratio:.1%}; "
          f"{args.resolution}^2 from a 1024^2 base grid; {args.repeats} runs each")
    print(f"reference: scipy EDT of the 1024^2 chart mask: {edt * 1e3:.1f} ms (median)")
    for method in ("exact", "edt"):
        mesh_to_gi(mesh, resolution=args.resolution, tsdf_method=method)  # warm-up
        runs = []
        for _ in range(args.repeats):
            stages: dict[str, float] = {}
            t0 = time.perf_counter()
            mesh_to_gi(mesh, resolution=args.resolution, tsdf_method=method, timings=stages)
            runs.append((time.perf_counter() - t0, stages))
        runs.sort(key=lambda r: r[0])
        total, stages = runs[len(runs) // 2]
        best = runs[0][0]
        breakdown = ", ".join(f"{k} {v * 1e3:.1f}" for k, v in stages.items())
        verdict = "meets" if total <= 0.1 else "misses"
        print(f"tsdf={method:5s}: median {total * 1e3:6.1f} ms, best {best * 1e3:6.1f} ms "
              f"= {total / edt:4.2f}x one EDT; {verdict} the 100 ms target")
        print(f"             stages (ms): {breakdown}")


if __name__ == "__main__":
    main()

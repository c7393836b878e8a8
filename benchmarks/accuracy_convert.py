"""Accuracy of the mesh -> DiffGI conversion: round-trip Hausdorff and TSDF zero levels.

    python benchmarks/accuracy_convert.py

Prints, for the example skirt and (when ../shared/fixtures is present) the
GarmentCode fixtures placed flat, the distance in base pixels of surface
between the geometry image and the mesh, both ways, at 256^2 and 1024^2; and
the distance of the TSDF's marching-squares zero level to the true outline
for test polygons (exact TSDF at 256^2, EDT at 1024^2 and downsampled).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from skimage.measure import find_contours

from diffgi.convert import mesh_to_gi
from diffgi.garment.io.garmentcode import flat_mesh as garmentcode_mesh
from diffgi.metrics import point_to_surface
from diffgi.metrics import sample_surface as _sample
from diffgi.shapes import skirt_mesh
from diffgi.tsdf import downsample, edt_tsdf, exact_tsdf, point_segment_distance, polygon_mask

FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"


def distance_to_mesh(points, mesh):
    return point_to_surface(points, mesh.verts_v3, mesh.faces_f3)


def sample_surface(mesh, n):
    return _sample(mesh.verts_v3, mesh.faces_f3, n)


def round_trip(name, mesh, resolution, method="exact"):
    gi = mesh_to_gi(mesh, resolution=resolution, tsdf_method=method)
    px = 0.01 / gi.meta.px_per_uv  # metres of surface per base pixel (UVs in cm)
    pts, _ = gi.points()
    rng = np.random.default_rng(0)
    if len(pts) > 100_000:
        pts = pts[rng.choice(len(pts), 100_000, replace=False)]
    d_gi = distance_to_mesh(pts.astype(np.float64), mesh) / px
    per = max(1, 2048 // resolution)
    g = (np.arange(resolution * per) + 0.5) / per
    x, y = np.meshgrid(g, g)
    pos, t = gi.sample(np.c_[x.ravel(), y.ravel()])
    d_mesh = cKDTree(pos[t > 0]).query(sample_surface(mesh, 100_000))[0] / px
    radius = np.sqrt(0.5) * gi.meta.base_resolution / resolution / per
    print(f"{name:18s} {resolution:5d} {method:5s} {len(gi.meta.charts):3d}  {d_gi.max():7.3f}  "
          f"{np.percentile(d_mesh, 99):7.3f}  {d_mesh.max():7.3f}  {radius:6.3f}")


def _segments(p):
    return np.stack([p, np.roll(p, -1, axis=0)], axis=1)


def zero_level(field, seg, scale=1.0):
    pts = (np.concatenate(find_contours(field, 0))[:, ::-1] + 0.5) * scale
    return point_segment_distance(pts, np.broadcast_to(seg[None], (len(pts),) + seg.shape)).min(axis=1)


def main() -> None:
    print("round trip, distances in base pixels of surface")
    print("mesh               res   tsdf  charts GI->mesh  mesh->GI p99 / max   (sampling radius)")
    meshes = [("skirt (folded)", skirt_mesh())]
    gc = FIXTURES / "garmentcode"
    if gc.is_dir():
        meshes += [(p.name.split("_spec")[0], garmentcode_mesh(p)) for p in sorted(gc.glob("*_specification.json"))]
    for name, mesh in meshes:
        for res in (256, 1024):
            round_trip(name, mesh, res)
    round_trip("skirt (folded)", meshes[0][1], 256, "edt")

    t = np.arange(96) * 2 * np.pi / 96
    shapes = {
        "96-gon": np.c_[120.2 + 70 * np.cos(t), 130.7 + 70 * np.sin(t)],
        "quad (~90 deg)": np.array([[60.2, 50.7], [200.1, 70.3], [190.6, 210.2], [40.3, 190.9]]),
        "7-point star": np.c_[
            128.3 + np.where(np.arange(14) % 2 == 0, 90, 50) * np.cos(np.arange(14) * np.pi / 7 + 0.3),
            127.6 + np.where(np.arange(14) % 2 == 0, 90, 50) * np.sin(np.arange(14) * np.pi / 7 + 0.3),
        ],
    }
    print("\nTSDF zero level: max distance of contour vertices to the outline")
    print("shape            exact@256 (px)  unsnapped  |  EDT@1024 (base px)  EDT->256 (base px) max / p99")
    for name, poly in shapes.items():
        seg = _segments(poly)
        inside = polygon_mask(seg, 256)
        ex = zero_level(exact_tsdf(seg, inside, 15 / 4), seg).max()
        raw = zero_level(exact_tsdf(seg, inside, 15 / 4, snap=False), seg).max()
        segb = _segments(poly * 4)
        tb = edt_tsdf(polygon_mask(segb, 1024), 15.0)
        eb = zero_level(tb, segb).max()
        ed = zero_level(downsample(tb, 4), segb, 4.0)
        print(f"{name:16s} {ex:12.5f}  {raw:10.5f}  |  {eb:12.3f}        {ed.max():8.3f} / {np.percentile(ed, 99):.3f}")


if __name__ == "__main__":
    main()

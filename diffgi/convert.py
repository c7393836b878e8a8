"""Mesh -> DiffGI conversion (the paper's Sec. 3.1).

Stages: charts -> AABB packing with one global scale -> barycentric
rasterisation of positions on the base grid (1024^2) -> box downsampling to
the working grid (256^2) -> dilation (linear extension at the chart edges,
nearest-inside fill beyond) -> 2D TSDF -> chart ids.

The TSDF is either the paper's EDT of the base-grid mask, box-downsampled
(``tsdf_method="edt"``), or the exact distance of each working pixel centre
to the chart boundary edges in UV (``"exact"``, the default: subpixel-correct
and cheaper, since it needs no base-grid distance transform).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from diffgi.charts import Layout, layout_mesh_charts, mesh_charts
from diffgi.geometry_image import TSDF_METHODS, GeometryImage, GIMeta
from diffgi.mesh import UVMesh
from diffgi.obj_io import load_mesh
from diffgi.raster import barycentric_coefficients, dilate, rasterize_reduced
from diffgi.tsdf import downsample, edt_tsdf, exact_tsdf, polygon_mask

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")


def check_resolution(resolution: int, base_resolution: int) -> int:
    """Validate the working and base resolutions; return the integer factor between them.

    Raises:
        ValueError: a resolution that is not a power of two, outside 64..1024
            (working) or below the working one (base).
    """
    for name, r, lo, hi in (("resolution", resolution, 64, 1024), ("base resolution", base_resolution, 64, 4096)):
        if not isinstance(r, (int, np.integer)) or r < 1 or (r & (r - 1)) != 0:
            raise ValueError(f"{name} must be a power of two, got {r!r}")
        if not lo <= r <= hi:
            raise ValueError(f"{name} must be between {lo} and {hi}, got {r}")
    if base_resolution < resolution:
        raise ValueError(f"base resolution {base_resolution} is below the resolution {resolution}")
    return base_resolution // resolution


def boundary_segments(mesh: UVMesh, face_chart_f: np.ndarray, tri_px_f32: np.ndarray) -> np.ndarray:
    """Chart boundary edges (edges used by one face of their chart) as canvas segments.

    Returns:
        ``(S, 2, 2)`` segments in the pixels ``tri_px_f32`` is given in.
    """
    fu = mesh.face_uvs_f3
    a = fu.ravel()
    b = np.roll(fu, -1, axis=1).ravel()
    chart = np.repeat(face_chart_f, 3)
    n = np.int64(max(len(mesh.uvs_t2), 1))
    key = (chart * n + np.minimum(a, b)) * n + np.maximum(a, b)
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    once = counts[inverse] == 1
    start = tri_px_f32.reshape(-1, 2)
    end = np.roll(tri_px_f32, -1, axis=1).reshape(-1, 2)
    return np.stack([start[once], end[once]], axis=1)


@contextmanager
def _stage(timings: dict[str, float] | None, name: str) -> Iterator[None]:
    t0 = time.perf_counter()
    yield
    if timings is not None:
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0


def mesh_to_gi(
    mesh: UVMesh,
    resolution: int = 256,
    base_resolution: int = 1024,
    tsdf_method: str = "exact",
    charts: str = "auto",
    padding: float | None = None,
    truncation: float = 15.0,
    rotations: np.ndarray | None = None,
    source: str = "",
    seams: tuple[dict, ...] = (),
    timings: dict[str, float] | None = None,
    layout: Layout | None = None,
) -> GeometryImage:
    """Convert a mesh into a DiffGI geometry image.

    Args:
        mesh: the mesh (positions in metres).
        resolution: working resolution ``R`` (power of two, 64..1024).
        base_resolution: sampling grid (power of two, >= ``R``); TSDF units.
        tsdf_method: ``"exact"`` or ``"edt"`` (the paper's).
        charts: chart mode, see :func:`diffgi.charts.mesh_charts`.
        padding: gap between charts in base pixels (default: 4 working pixels).
        truncation: TSDF clamp in base pixels.
        rotations: optional ``(C,)`` quarter turns per chart (augmentation).
        source: recorded in the metadata.
        seams: sewn edges recorded in the metadata (see
            :func:`diffgi.garment.layout.seams_meta`).
        timings: if given, filled with seconds per stage.
        layout: the charts' places on the canvas (base pixels, one placement per chart in the order
            :func:`~diffgi.charts.mesh_charts` gives them, e.g. a family's slots,
            :mod:`diffgi.garment.family_layout`); default: packed as tightly as they go (with ``rotations``).

    Returns:
        The :class:`GeometryImage` at the working resolution.

    Raises:
        ValueError: invalid mesh, resolution, method or charts.
    """
    factor = check_resolution(resolution, base_resolution)
    if tsdf_method not in TSDF_METHODS:
        raise ValueError(f"unknown TSDF method {tsdf_method!r}; choose 'exact' or 'edt'")
    if not truncation > 0:
        raise ValueError(f"truncation must be positive, got {truncation}")
    mesh.validate(source or "mesh")
    if padding is None:
        padding = 4.0 * factor
    with _stage(timings, "charts"):
        mesh, face_chart, names = mesh_charts(mesh, charts)
        if layout is None:
            layout = layout_mesh_charts(mesh, face_chart, names, base_resolution, padding, rotations)
        elif [c.name for c in layout.charts] != list(names) or layout.resolution != base_resolution:
            raise ValueError(f"the layout places {[c.name for c in layout.charts]} on {layout.resolution} px, not "
                             f"the mesh's charts {list(names)} on {base_resolution}")
    with _stage(timings, "raster"):
        tri_px = layout_triangles(mesh, face_chart, layout)
        tri_pos = mesh.triangles_f33
        coef, _ = barycentric_coefficients(tri_px)
        mask_b, pos_w, coverage, face_w = rasterize_reduced(
            tri_px, base_resolution, factor, tri_pos, want_mask=tsdf_method == "edt", coef_f33=coef
        )
        if not (coverage > 0).any():
            raise ValueError("the charts cover no pixel centre; raise the resolution")
    with _stage(timings, "dilate"):
        pos_w = dilate(pos_w, coverage, face_w, coef, tri_pos, factor)
    with _stage(timings, "tsdf"):
        if tsdf_method == "edt":
            tsdf_w = downsample(edt_tsdf(mask_b, truncation), factor)
        else:
            seg = boundary_segments(mesh, face_chart, tri_px / factor)
            inside_w = polygon_mask(seg, resolution)
            tsdf_w = exact_tsdf(seg, inside_w, truncation / factor) * factor
    with _stage(timings, "charts_ids"):
        chart_w = chart_ids(face_w, face_chart, tsdf_w)
    lo, hi = mesh.verts_v3.min(axis=0), mesh.verts_v3.max(axis=0)
    meta = GIMeta(
        resolution=resolution,
        base_resolution=base_resolution,
        truncation=float(truncation),
        tsdf_method=tsdf_method,
        px_per_uv=layout.px_per_uv,
        padding=layout.padding,
        fill_ratio=layout.fill_ratio,
        charts=layout.charts,
        center=tuple(float(x) for x in (lo + hi) / 2),  # type: ignore[arg-type]
        scale=float(max((hi - lo).max() / 2, 1e-12)),
        source=source,
        seams=tuple(seams),
    )
    return GeometryImage(position=pos_w.transpose(2, 0, 1), tsdf=tsdf_w, chart=chart_w, meta=meta)


def layout_triangles(mesh: UVMesh, face_chart_f: np.ndarray, layout: Layout) -> np.ndarray:
    """``(F, 3, 2)`` canvas pixels of every face corner under ``layout``."""
    uv = mesh.uvs_t2[mesh.face_uvs_f3].reshape(-1, 2)
    return layout.uv_to_canvas(uv, np.repeat(face_chart_f, 3)).reshape(-1, 3, 2)


def chart_ids(face_w: np.ndarray, face_chart_f: np.ndarray, tsdf_w: np.ndarray) -> np.ndarray:
    """Chart id of every inside pixel (``tsdf > 0``) from the nearest covered pixel; ``-1`` outside."""
    from scipy import ndimage

    covered = face_w >= 0
    _, (qi, qj) = ndimage.distance_transform_edt(~covered, return_indices=True)
    chart = face_chart_f[face_w[qi, qj]].astype(np.int32)
    return np.where(tsdf_w > 0, chart, -1).astype(np.int32)


def convert_file(
    mesh_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    **options,
) -> GeometryImage:
    """Load a mesh file, convert it and write the EXR atomically.

    Keyword options are those of :func:`mesh_to_gi`.
    """
    mesh_path = Path(mesh_path)
    mesh = load_mesh(mesh_path)
    gi = mesh_to_gi(mesh, source=mesh_path.name, **options)
    gi.save(out_path)
    return gi


def find_meshes(folder: str | os.PathLike[str]) -> list[Path]:
    """Mesh files (by suffix) under ``folder``, sorted, recursively."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder")
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in MESH_SUFFIXES and p.is_file())


def convert_many(meshes: Iterable[UVMesh], **options) -> list[GeometryImage]:
    """Convert several meshes with the same options (batch helper)."""
    return [mesh_to_gi(m, **options) for m in meshes]

"""A pattern on the geometry-image canvas: layout, occupancy, exact TSDF, chart map; flat meshes.

The layout uses the same AABB packing with one global scale as meshes do
(:func:`diffgi.charts.pack_charts`), with the panels' outlines as charts, so
a pattern's TSDF and a drape of it rasterised by panel coordinates line up.
"""

from __future__ import annotations

import functools

import numpy as np

from diffgi.charts import Layout, pack_charts
from diffgi.garment.pattern import Pattern
from diffgi.mesh import UVMesh
from diffgi.shapes import merge_panels, triangulate_outline
from diffgi.tsdf import exact_tsdf, polygon_mask


def _ccw(outline: np.ndarray) -> np.ndarray:
    x, y = outline.T
    return outline if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) >= 0 else outline[::-1]


def pattern_layout(
    pattern: Pattern, resolution: int = 1024, padding: float = 16.0, rotations: np.ndarray | None = None
) -> Layout:
    """Pack the panels on a ``resolution`` canvas (base pixels); ``px_per_uv`` is pixels per cm."""
    outlines = [p.outline() for p in pattern.panels]
    lo = np.array([o.min(axis=0) for o in outlines])
    hi = np.array([o.max(axis=0) for o in outlines])
    area = np.array([abs(_shoelace(o)) for o in outlines])
    return pack_charts(lo, hi, area, pattern.panel_names, resolution, padding, rotations)


def _shoelace(o: np.ndarray) -> float:
    x, y = o.T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def outline_segments(pattern: Pattern, layout: Layout, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """All outline segments on a ``resolution`` grid, and the panel index of each; ``((S, 2, 2), (S,))``."""
    scale = resolution / layout.resolution
    segs, owner = [], []
    for k, p in enumerate(pattern.panels):
        o = p.outline()
        xy = layout.uv_to_canvas(o, np.full(len(o), k)) * scale
        segs.append(np.stack([xy, np.roll(xy, -1, axis=0)], axis=1))
        owner.append(np.full(len(xy), k))
    return np.concatenate(segs), np.concatenate(owner)


def occupancy(pattern: Pattern, layout: Layout, resolution: int) -> np.ndarray:
    """``(R, R)`` bool: pixel centres inside a panel."""
    seg, _ = outline_segments(pattern, layout, resolution)
    return polygon_mask(seg, resolution)


def chart_map(pattern: Pattern, layout: Layout, resolution: int) -> np.ndarray:
    """``(R, R)`` int32 panel index of every pixel centre inside a panel, ``-1`` elsewhere."""
    seg, owner = outline_segments(pattern, layout, resolution)
    out = np.full((resolution, resolution), -1, dtype=np.int32)
    for k in range(len(pattern.panels)):
        out[polygon_mask(seg[owner == k], resolution)] = k
    return out


def pattern_tsdf(pattern: Pattern, layout: Layout, resolution: int, truncation: float = 15.0) -> np.ndarray:
    """``(R, R)`` float32 exact TSDF of the panels in *base* pixels (the layout's grid), clamped."""
    return pattern_fields(pattern, layout, resolution, truncation)[0]


def pattern_fields(pattern: Pattern, layout: Layout, resolution: int,
                   truncation: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    """The panels' exact TSDF and chart map on a ``resolution`` grid, made panel by panel.

    The layout keeps panels apart, so the TSDF of all of them is the largest of each panel's own
    (inside a panel its own boundary is the nearest; outside, the nearest panel's is), and each
    panel's is computed on the pixels within reach of it only and kept for the next call: an edit of
    one panel in an unchanged layout recomputes that panel alone.

    Returns:
        ``(tsdf_rr, chart_rr)``: ``(R, R)`` float32 TSDF in *base* pixels (the layout's grid), clamped at
        ``truncation``; ``(R, R)`` int32 panel index of every pixel with a positive TSDF, ``-1`` elsewhere.
    """
    factor = layout.resolution / resolution
    band = float(truncation) / factor
    seg, owner = outline_segments(pattern, layout, resolution)
    tsdf = np.full((resolution, resolution), -band, dtype=np.float32)
    chart = np.full((resolution, resolution), -1, dtype=np.int32)
    for k in range(len(pattern.panels)):
        mine = np.ascontiguousarray(seg[owner == k], dtype=np.float64)
        (y0, x0), crop = _panel_tsdf(mine.tobytes(), len(mine), resolution, band)
        window = np.s_[y0 : y0 + crop.shape[0], x0 : x0 + crop.shape[1]]
        here = tsdf[window]
        chart[window][crop > here] = k  # panels do not overlap: the larger value is the panel's own inside
        np.maximum(here, crop, out=here)
    chart[tsdf <= 0] = -1
    return tsdf * np.float32(factor), chart


@functools.lru_cache(maxsize=48)  # a crop is at most R x R float32: 12 MB in all at R = 256
def _panel_tsdf(seg_bytes: bytes, n: int, resolution: int, band: float) -> tuple[tuple[int, int], np.ndarray]:
    """One panel's exact TSDF (grid pixels) on the square of the grid that holds every pixel within reach of its
    outline; ``((row, column) of the square's corner, (h, w) float32)``, cut to the grid."""
    seg = np.frombuffer(seg_bytes, dtype=np.float64).reshape(n, 2, 2)
    margin = int(np.ceil(band)) + 2
    lo = np.maximum(np.floor(seg.reshape(-1, 2).min(axis=0)).astype(int) - margin, 0)  # (x, y)
    hi = np.minimum(np.ceil(seg.reshape(-1, 2).max(axis=0)).astype(int) + margin, resolution)
    side = int(max(hi - lo))
    local = seg - lo.astype(np.float64)
    crop = exact_tsdf(local, polygon_mask(local, side), band)
    h, w = int(hi[1] - lo[1]), int(hi[0] - lo[0])
    crop = crop[:h, :w]
    crop.setflags(write=False)
    return (int(lo[1]), int(lo[0])), crop


def seams_meta(pattern: Pattern) -> tuple[dict, ...]:
    """The pattern's seams as geometry-image metadata."""
    return tuple(s.to_meta() for s in pattern.seams)


def panel_triangles(pattern: Pattern, max_area: float = 4.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per panel, a quality triangulation ``(uv_v2 cm, faces_f3)`` of its outline (counter-clockwise)."""
    return [triangulate_outline(_ccw(p.outline()), max_area=max_area) for p in pattern.panels]


def placed_positions(pattern: Pattern, k: int, uv_v2: np.ndarray, units_per_metre: float = 100.0) -> np.ndarray:
    """``(N, 3)`` positions (metres) of ``(N, 2)`` pattern points (cm) of panel ``k`` at its placement
    (:func:`panel_positions`)."""
    return panel_positions(pattern.panels[k], uv_v2, units_per_metre)


def panel_positions(panel, uv_v2: np.ndarray, units_per_metre: float = 100.0) -> np.ndarray:
    """``(N, 3)`` positions (metres; cm with ``units_per_metre=1``) of ``(N, 2)`` points (cm) of a panel at its
    placement: bent by its wrap (if any), rotated, then translated."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler("xyz", panel.rotation, degrees=True)
    uv = np.asarray(uv_v2, dtype=np.float64).reshape(-1, 2)
    local = panel.wrap.bend(uv) if panel.wrap is not None else np.c_[uv, np.zeros(len(uv))]
    return (rot.apply(local) + np.asarray(panel.translation)) / units_per_metre


def mesh_placement(pattern: Pattern, mesh: UVMesh) -> np.ndarray:
    """``(V, 3)`` where each vertex of a garment mesh starts a drape (metres, :func:`placed_positions`).

    The mesh's UVs are pattern centimetres and its groups the pattern's panels (as a planned mesh's are); a vertex
    on a welded seam belongs to two panels and starts halfway between its two placements. A vertex of no known
    panel starts where it is.

    Raises:
        ValueError: a mesh without UVs.
    """
    if mesh.uvs_t2 is None or mesh.face_uvs_f3 is None:
        raise ValueError("the mesh has no UVs: its vertices' places in the pattern are unknown")
    names = pattern.panel_names
    panel_of_group = np.array([names.index(g) if g in names else -1 for g in mesh.group_names])
    corner_panel = np.repeat(panel_of_group[mesh.face_groups_f], 3)
    corner_vert = mesh.faces_f3.reshape(-1)
    corner_uv = np.asarray(mesh.uvs_t2, dtype=np.float64)[mesh.face_uvs_f3.reshape(-1)]
    total = np.zeros((len(mesh.verts_v3), 3))
    count = np.zeros(len(mesh.verts_v3))
    for k in np.unique(corner_panel[corner_panel >= 0]):  # each panel's placement of a vertex counts once
        sel = corner_panel == k
        here, n = np.zeros_like(total), np.zeros_like(count)
        np.add.at(here, corner_vert[sel], placed_positions(pattern, int(k), corner_uv[sel]))
        np.add.at(n, corner_vert[sel], 1.0)
        on = n > 0
        total[on] += here[on] / n[on, None]
        count[on] += 1.0
    known = count > 0
    out = np.array(mesh.verts_v3, dtype=np.float64)
    out[known] = total[known] / count[known, None]
    return out


def placement_map(pattern: Pattern, layout: Layout, chart_rr: np.ndarray) -> np.ndarray:
    """``(3, R, R)`` float32: where each pixel's pattern point starts a drape (metres, :func:`placed_positions`).

    Pixel centres are mapped back to their panel's UV through the layout's chart affines;
    pixels outside every panel (``chart_rr < 0``) are 0. The map tells a drape generator
    which panel goes where on the body (left from right sleeve, front from back, the
    body's height), which the panel outlines alone do not.

    Args:
        chart_rr: ``(R, R)`` panel index of every pixel (``-1`` outside), e.g. :func:`chart_map`.

    Raises:
        ValueError: a chart map that is not square or names a panel the layout lacks.
    """
    chart_rr = np.asarray(chart_rr)
    r = chart_rr.shape[0]
    if chart_rr.ndim != 2 or chart_rr.shape[1] != r:
        raise ValueError(f"the chart map must be square (R, R), got {chart_rr.shape}")
    if chart_rr.max(initial=-1) >= len(layout.charts) or len(layout.charts) != len(pattern.panels):
        raise ValueError(f"the chart map names panel {int(chart_rr.max())}, the layout has {len(layout.charts)} "
                         f"charts and the pattern {len(pattern.panels)} panels")
    out = np.zeros((3, r, r), dtype=np.float32)
    factor = layout.resolution / r
    affines = layout.chart_affines()  # (C, 2, 3): uv -> canvas
    for k in np.unique(chart_rr[chart_rr >= 0]):
        iy, ix = np.nonzero(chart_rr == k)
        out[:, iy, ix] = _panel_placement(pattern.panels[k], affines[k].tobytes(), iy.tobytes(), ix.tobytes(),
                                          factor)
    return out


@functools.lru_cache(maxsize=24)  # key and value about 0.5 MB for a large panel at R = 256
def _panel_placement(panel, affine_bytes: bytes, iy_bytes: bytes, ix_bytes: bytes, factor: float) -> np.ndarray:
    """``(3, n)`` float32 placed positions (metres) of one panel's pixel centres ``(iy, ix)`` (grid pixels), its
    chart mapping ``(u, v, 1)`` to canvas pixels by ``affine``; kept for an edit that leaves the panel as it was."""
    affine = np.frombuffer(affine_bytes, dtype=np.float64).reshape(2, 3)
    iy, ix = np.frombuffer(iy_bytes, dtype=np.intp), np.frombuffer(ix_bytes, dtype=np.intp)
    canvas = np.stack([(ix + 0.5) * factor, (iy + 0.5) * factor], axis=1)
    uv = np.linalg.solve(affine[:, :2], (canvas - affine[:, 2]).T).T
    out = panel_positions(panel, uv).T.astype(np.float32)
    out.setflags(write=False)
    return out


def flat_mesh(pattern: Pattern, max_area: float = 4.0) -> UVMesh:
    """The panels triangulated and placed flat in 3D: UVs in cm, metres, one group per panel."""
    parts = []
    for k, (uv, faces) in enumerate(panel_triangles(pattern, max_area)):
        parts.append((pattern.panels[k].name, uv, placed_positions(pattern, k, uv), faces))
    return merge_panels(parts)


def keep_layout(old: Layout, pattern: Pattern) -> Layout | None:
    """The previous layout re-used for an edited pattern, or ``None`` if the edit does not fit in it.

    Unchanged panels keep their placement exactly (so the latent outside an
    edited panel still describes the same pixels). An edited panel keeps its
    box's corner and rotation; its box may grow as long as it stays on the
    canvas and clear of the other boxes by the layout's padding.
    """
    if [c.name for c in old.charts] != pattern.panel_names:
        return None
    charts, boxes = [], []
    for c, panel in zip(old.charts, pattern.panels, strict=True):
        o = panel.outline()
        lo, hi = o.min(axis=0), o.max(axis=0)
        if np.all(lo >= np.asarray(c.uv_min) - 1e-9) and np.all(hi <= np.asarray(c.uv_max) + 1e-9):
            charts.append(c)
        else:
            charts.append(type(c)(c.name, (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])), c.rotation,
                                  c.offset))
        w = (charts[-1].uv_max[0] - charts[-1].uv_min[0]) * old.px_per_uv
        h = (charts[-1].uv_max[1] - charts[-1].uv_min[1]) * old.px_per_uv
        w, h = (h, w) if charts[-1].rotation % 2 else (w, h)
        boxes.append((c.offset[0], c.offset[1], c.offset[0] + w, c.offset[1] + h))
    half = old.padding / 2
    for k, (x0, y0, x1, y1) in enumerate(boxes):
        if x0 < half - 1e-6 or y0 < half - 1e-6 or x1 > old.resolution - half + 1e-6 or \
                y1 > old.resolution - half + 1e-6:
            return None
        for q in range(k + 1, len(boxes)):
            a0, b0, a1, b1 = boxes[q]
            if x0 < a1 + old.padding - 1e-6 and a0 < x1 + old.padding - 1e-6 and \
                    y0 < b1 + old.padding - 1e-6 and b0 < y1 + old.padding - 1e-6:
                if charts[k] is old.charts[k] and charts[q] is old.charts[q]:
                    continue  # both unchanged: as they were
                return None
    return Layout(old.resolution, old.px_per_uv, old.padding, tuple(charts), old.fill_ratio)

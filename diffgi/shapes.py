"""Synthetic multi-chart garment meshes with UVs, for examples, tests and benchmarks.

Panels are flat 2D outlines in centimetres (their UVs), triangulated with
`triangle`, then mapped into 3D (metres). :func:`skirt_mesh` gives a two-panel
skirt with wrinkles and a cut-out, so it has several charts, open boundaries
on the outside and inside of a chart, and curvature.
"""

from __future__ import annotations

import numpy as np

from diffgi.mesh import UVMesh


def triangulate_outline(
    outline_n2: np.ndarray,
    holes: list[np.ndarray] | tuple = (),
    max_area: float | None = None,
    keep_boundary: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Quality-triangulate a closed outline (with optional holes) in the plane.

    Args:
        outline_n2: ``(N, 2)`` outline, not repeating its first point.
        holes: outlines of holes inside it.
        max_area: largest triangle area (outline units squared); ``None`` for no limit.
        keep_boundary: add no vertices on the outline (the outline's points are
            then exactly the boundary vertices, first and in order).

    Returns:
        ``(verts_v2, faces_f3)``, faces counter-clockwise.

    Raises:
        ValueError: fewer than three points.
    """
    import triangle

    loops = [np.asarray(outline_n2, dtype=np.float64)] + [np.asarray(h, dtype=np.float64) for h in holes]
    if any(len(loop) < 3 for loop in loops):
        raise ValueError("an outline needs at least three points")
    verts, segs, hole_pts = [], [], []
    start = 0
    for k, loop in enumerate(loops):
        n = len(loop)
        verts.append(loop)
        idx = np.arange(n) + start
        segs.append(np.stack([idx, np.roll(idx, -1)], axis=1))
        start += n
        if k > 0:
            hole_pts.append(loop.mean(axis=0))
    data = {"vertices": np.concatenate(verts), "segments": np.concatenate(segs)}
    if hole_pts:
        data["holes"] = np.array(hole_pts)
    opts = "pq30" + (f"a{max_area:.8f}" if max_area else "") + ("Y" if keep_boundary else "") + "Q"
    out = triangle.triangulate(data, opts)
    v, f = out["vertices"], out["triangles"].astype(np.int64)
    a = v[f[:, 1]] - v[f[:, 0]]
    b = v[f[:, 2]] - v[f[:, 0]]
    cw = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < 0
    f[cw] = f[cw][:, [0, 2, 1]]
    return v, f


def merge_panels(panels: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> UVMesh:
    """Join panels ``(name, uv_v2, xyz_v3, faces_f3)`` into one mesh, one group each.

    Positions and UVs share indices within a panel; panels share nothing.
    """
    verts, uvs, faces, groups = [], [], [], []
    offset = 0
    for g, (_, uv, xyz, f) in enumerate(panels):
        verts.append(xyz)
        uvs.append(uv)
        faces.append(f + offset)
        groups.append(np.full(len(f), g))
        offset += len(xyz)
    f = np.concatenate(faces)
    return UVMesh(
        verts_v3=np.concatenate(verts),
        faces_f3=f,
        uvs_t2=np.concatenate(uvs),
        face_uvs_f3=f.copy(),
        face_groups_f=np.concatenate(groups),
        group_names=[p[0] for p in panels],
    )


def skirt_mesh(
    waist: float = 70.0,
    hem: float = 110.0,
    length: float = 60.0,
    max_area: float = 4.0,
    wrinkle: float = 1.5,
    cutout: bool = True,
) -> UVMesh:
    """A two-panel (front/back) flared skirt around the vertical axis.

    Args:
        waist, hem: circumferences at the top and at the hem (cm).
        length: panel height (cm).
        max_area: largest triangle in cm^2 (4 cm^2 gives ~2.4K faces; 0.2 ~50K).
        wrinkle: amplitude of the radial folds near the hem (cm).
        cutout: cut an oval window out of the front panel (an inner boundary).

    Returns:
        A :class:`UVMesh` in metres with UVs in cm and groups ``front``, ``back``.
    """
    half_top, half_hem = waist / 4.0, hem / 4.0
    n_hem = 24
    xs = np.linspace(half_hem, -half_hem, n_hem)
    sag = 2.0 * (1.0 - (xs / half_hem) ** 2)  # the hem curves down at the centre
    # order: waist left -> waist right -> hem right ... hem left (counter-clockwise in UV)
    outline = np.concatenate([np.stack([xs[::-1], -sag[::-1]], axis=1), [[half_top, length], [-half_top, length]]])
    panels = []
    for name, theta0, hole in (("front", 0.0, cutout), ("back", np.pi, False)):
        holes = []
        if hole:
            t = np.linspace(0, 2 * np.pi, 20, endpoint=False)
            holes.append(np.stack([6.0 * np.cos(t), 0.55 * length + 4.0 * np.sin(t)], axis=1))
        uv, f = triangulate_outline(outline, holes, max_area)
        u, v = uv[:, 0], uv[:, 1]
        frac = np.clip(v / length, -0.2, 1.0)
        half_w = half_hem + (half_top - half_hem) * frac
        radius = (half_w * 4.0) / (2.0 * np.pi)
        theta = theta0 + (u / half_w) * (np.pi / 2.0) * (1.0 if name == "front" else -1.0)
        r = radius + wrinkle * (1.0 - frac) * np.sin(8.0 * theta)
        xyz = np.stack([r * np.sin(theta), 40.0 + v, r * np.cos(theta)], axis=1) / 100.0
        panels.append((name, uv, xyz, f))
    return merge_panels(panels)

"""UV charts of a mesh and their AABB packing into the square geometry-image canvas.

Canvas coordinates are pixels of the base grid, ``x`` to the right and ``y``
down; pixel ``(i, j)`` samples ``(j + 0.5, i + 0.5)``. A chart's UVs map to
the canvas by one global scale (``px_per_uv``, the same for every chart), a
flip of ``v`` (so panels stay upright), an optional quarter turn and an offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.mesh import UVMesh

CHART_MODES = ("auto", "groups", "islands", "xatlas")


@dataclass(frozen=True)
class ChartPlacement:
    """Where one chart sits on the canvas.

    Attributes:
        name: chart (panel) name.
        uv_min: ``(u, v)`` lower corner of the chart's UV bounding box.
        uv_max: ``(u, v)`` upper corner.
        rotation: quarter turns applied after scaling (0..3).
        offset: ``(x, y)`` canvas pixel of the rotated box's top-left corner.
    """

    name: str
    uv_min: tuple[float, float]
    uv_max: tuple[float, float]
    rotation: int
    offset: tuple[float, float]

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return {
            "name": self.name,
            "uv_min": list(self.uv_min),
            "uv_max": list(self.uv_max),
            "rotation": self.rotation,
            "offset": list(self.offset),
        }

    @classmethod
    def from_dict(cls, d: dict) -> ChartPlacement:
        """Inverse of :meth:`to_dict`."""
        return cls(
            name=str(d["name"]),
            uv_min=(float(d["uv_min"][0]), float(d["uv_min"][1])),
            uv_max=(float(d["uv_max"][0]), float(d["uv_max"][1])),
            rotation=int(d["rotation"]),
            offset=(float(d["offset"][0]), float(d["offset"][1])),
        )


@dataclass(frozen=True)
class Layout:
    """A packing of charts on a square canvas of ``resolution`` pixels."""

    resolution: int
    px_per_uv: float
    padding: float
    charts: tuple[ChartPlacement, ...]
    fill_ratio: float

    def chart_affines(self) -> np.ndarray:
        """``(C, 2, 3)`` maps from ``(u, v, 1)`` to canvas ``(x, y)``, one per chart."""
        s = self.px_per_uv
        out = np.zeros((len(self.charts), 2, 3))
        for k, c in enumerate(self.charts):
            w = (c.uv_max[0] - c.uv_min[0]) * s
            h = (c.uv_max[1] - c.uv_min[1]) * s
            # local (x, y) = (s (u - umin), s (vmax - v)); then a quarter turn in the box
            local = np.array([[s, 0.0, -s * c.uv_min[0]], [0.0, -s, s * c.uv_max[1]]])
            turn = {
                0: np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
                1: np.array([[0.0, -1.0, h], [1.0, 0.0, 0.0]]),
                2: np.array([[-1.0, 0.0, w], [0.0, -1.0, h]]),
                3: np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, w]]),
            }[c.rotation % 4]
            m = turn[:, :2] @ local
            m[:, 2] += turn[:, 2] + np.asarray(c.offset)
            out[k] = m
        return out

    def uv_to_canvas(self, uv_n2: np.ndarray, chart_n: np.ndarray) -> np.ndarray:
        """Map UVs of the given charts to canvas pixels.

        Args:
            uv_n2: ``(N, 2)`` UVs.
            chart_n: ``(N,)`` chart index of each UV.

        Returns:
            ``(N, 2)`` float64 canvas ``(x, y)`` in base pixels.
        """
        uv_n2 = np.asarray(uv_n2, dtype=np.float64)
        m = self.chart_affines().reshape(-1, 6).T  # (6, C): flat gathers below
        c = np.asarray(chart_n, dtype=np.int64)
        u, v = uv_n2[:, 0], uv_n2[:, 1]
        x = m[0, c] * u + m[1, c] * v + m[2, c]
        y = m[3, c] * u + m[4, c] * v + m[5, c]
        return np.stack([x, y], axis=1)


def mesh_charts(mesh: UVMesh, mode: str = "auto") -> tuple[UVMesh, np.ndarray, list[str]]:
    """Split a mesh into UV charts.

    Args:
        mesh: the mesh.
        mode: ``"groups"`` (one chart per OBJ group), ``"islands"`` (one per
            connected UV island), ``"xatlas"`` (new UVs from xatlas, one chart
            per island) or ``"auto"`` (groups when there are several, islands
            otherwise, xatlas when the mesh has no UVs).

    Returns:
        ``(mesh, face_chart_f, names)``: the mesh (with xatlas UVs if computed),
        the chart index of every face, and the chart names.

    Raises:
        ValueError: unknown mode, or missing UVs for a UV mode.
    """
    if mode not in CHART_MODES:
        raise ValueError(f"unknown chart mode {mode!r}; choose one of {', '.join(CHART_MODES)}")
    if mode == "xatlas" or (mode == "auto" and not mesh.has_uvs):
        mesh = _xatlas_uvs(mesh)
        mode = "islands"
    if not mesh.has_uvs:
        raise ValueError(f"the mesh has no UVs, so chart mode {mode!r} cannot apply; use 'xatlas'")
    used = np.unique(mesh.face_groups_f)
    if mode == "auto":
        mode = "groups" if len(used) > 1 else "islands"
    if mode == "groups":
        remap = -np.ones(len(mesh.group_names), dtype=np.int64)
        remap[used] = np.arange(len(used))
        face_chart = remap[mesh.face_groups_f]
        names = [mesh.group_names[g] for g in used]
    else:
        face_chart, names = _uv_islands(mesh)
    return mesh, face_chart, names


def _uv_islands(mesh: UVMesh) -> tuple[np.ndarray, list[str]]:
    """Connected components of faces that share UV vertices."""
    from scipy.sparse import coo_matrix  # here, not at the top: the command line's parser imports this module
    from scipy.sparse.csgraph import connected_components

    fu = mesh.face_uvs_f3
    n_faces, n_uv = len(fu), len(mesh.uvs_t2)
    rows = np.repeat(np.arange(n_faces), 3)
    graph = coo_matrix((np.ones(3 * n_faces), (rows, fu.ravel() + n_faces)), shape=(n_faces + n_uv,) * 2)
    _, labels = connected_components(graph, directed=False)
    face_labels = labels[:n_faces]
    uniq, face_chart = np.unique(face_labels, return_inverse=True)
    # Name islands after the group holding most of their faces.
    names = []
    for c in range(len(uniq)):
        groups = mesh.face_groups_f[face_chart == c]
        main = mesh.group_names[int(np.bincount(groups).argmax())]
        names.append(main if len(uniq) == 1 else f"{main}_{c}")
    return face_chart.astype(np.int64), names


def _xatlas_uvs(mesh: UVMesh) -> UVMesh:
    """New UVs from xatlas (one island per chart, uniform texel density)."""
    import xatlas

    vmapping, indices, uvs = xatlas.parametrize(
        mesh.verts_v3.astype(np.float32), mesh.faces_f3.astype(np.uint32)
    )
    faces = vmapping[indices].astype(np.int64)
    if faces.shape != mesh.faces_f3.shape:
        raise ValueError("xatlas changed the face count; the mesh may be degenerate")
    return UVMesh(
        verts_v3=mesh.verts_v3,
        faces_f3=faces,
        uvs_t2=uvs.astype(np.float64),
        face_uvs_f3=indices.astype(np.int64),
        face_groups_f=mesh.face_groups_f,
        group_names=mesh.group_names,
    )


def chart_uv_stats(mesh: UVMesh, face_chart_f: np.ndarray, n_charts: int) -> tuple[np.ndarray, ...]:
    """UV bounding boxes and areas of the charts.

    Returns:
        ``(uv_min_c2, uv_max_c2, area_c)``.

    Raises:
        ValueError: a chart with no faces or zero UV area (degenerate UVs).
    """
    uv = mesh.uvs_t2[mesh.face_uvs_f3]  # (F, 3, 2)
    u, v = uv[:, :, 0], uv[:, :, 1]
    a = 0.5 * ((u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (v[:, 1] - v[:, 0]) * (u[:, 2] - u[:, 0]))
    counts = np.bincount(face_chart_f, minlength=n_charts)
    if (counts == 0).any():
        raise ValueError(f"chart {int(np.flatnonzero(counts == 0)[0])} has no faces")
    lo_u = np.minimum(np.minimum(u[:, 0], u[:, 1]), u[:, 2])
    lo_v = np.minimum(np.minimum(v[:, 0], v[:, 1]), v[:, 2])
    hi_u = np.maximum(np.maximum(u[:, 0], u[:, 1]), u[:, 2])
    hi_v = np.maximum(np.maximum(v[:, 0], v[:, 1]), v[:, 2])
    uv_min, uv_max = np.empty((n_charts, 2)), np.empty((n_charts, 2))
    for k in range(n_charts):
        sel = face_chart_f == k
        uv_min[k] = lo_u[sel].min(), lo_v[sel].min()
        uv_max[k] = hi_u[sel].max(), hi_v[sel].max()
    area = np.bincount(face_chart_f, weights=np.abs(a), minlength=n_charts)
    span = (uv_max - uv_min).max()
    for c in np.flatnonzero(area <= 1e-12 * max(span, 1e-300) ** 2):
        raise ValueError(f"chart {c} has zero UV area; its UVs are degenerate")
    return uv_min, uv_max, area


def _shelf_pack(sizes_c2: np.ndarray, order: np.ndarray, side: float) -> np.ndarray | None:
    """Shelf-pack boxes (in the given order) into a ``side`` square; ``None`` if they do not fit."""
    pos = np.zeros_like(sizes_c2)
    x = y = shelf_h = 0.0
    for c in order:
        w, h = sizes_c2[c]
        if w > side or h > side:
            return None
        if x + w > side:
            y += shelf_h
            x = shelf_h = 0.0
        if y + h > side:
            return None
        pos[c] = (x, y)
        x += w
        shelf_h = max(shelf_h, h)
    return pos


def pack_charts(
    uv_min_c2: np.ndarray,
    uv_max_c2: np.ndarray,
    uv_area_c: np.ndarray,
    names: list[str],
    resolution: int,
    padding: float,
    rotations: np.ndarray | None = None,
) -> Layout:
    """AABB shelf packing with one global scale, searched to maximise the fill ratio.

    Every box is grown by ``padding`` pixels (so charts are at least
    ``padding`` apart and ``padding / 2`` from the canvas edge); several box
    orders are tried, and for each the largest feasible scale is found by
    bisection. The packing is centred on the canvas.

    Args:
        uv_min_c2, uv_max_c2: ``(C, 2)`` UV bounding boxes.
        uv_area_c: ``(C,)`` UV areas (for the fill ratio).
        names: chart names.
        resolution: canvas side in pixels.
        padding: gap between charts in canvas pixels.
        rotations: ``(C,)`` quarter turns per chart (default none).

    Returns:
        The :class:`Layout`.
    """
    uv_min_c2 = np.asarray(uv_min_c2, dtype=np.float64)
    uv_max_c2 = np.asarray(uv_max_c2, dtype=np.float64)
    n = len(names)
    rot = np.zeros(n, dtype=np.int64) if rotations is None else np.asarray(rotations, np.int64) % 4
    wh = uv_max_c2 - uv_min_c2
    wh = np.where((rot % 2 == 1)[:, None], wh[:, ::-1], wh)
    if (wh <= 0).any():
        bad = names[int(np.flatnonzero((wh <= 0).any(axis=1))[0])]
        raise ValueError(f"chart '{bad}' has zero UV extent")
    side = float(resolution)
    if padding * 2 >= side:
        raise ValueError(f"padding {padding} px leaves no room on a {resolution} px canvas")
    orders = [
        np.argsort(-wh[:, 1], kind="stable"),
        np.argsort(-wh[:, 0], kind="stable"),
        np.argsort(-wh.prod(axis=1), kind="stable"),
        np.argsort(-wh.max(axis=1), kind="stable"),
    ]
    hi = (side - padding) / wh.max()
    best_s, best = 0.0, None
    for order in orders:
        lo, up = 0.0, hi
        if _shelf_pack(wh * up + padding, order, side) is not None:
            lo = up
        for _ in range(40):
            if up - lo <= 1e-6 * up:
                break
            mid = 0.5 * (lo + up)
            if _shelf_pack(wh * mid + padding, order, side) is not None:
                lo = mid
            else:
                up = mid
        if lo > best_s:
            best_s, best = lo, _shelf_pack(wh * lo + padding, order, side)
    if best is None or best_s <= 0:
        raise ValueError("the charts cannot be packed on the canvas; reduce the padding")
    extent = (best + wh * best_s + padding).max(axis=0)
    offsets = best + padding / 2 + (side - extent) / 2
    placements = tuple(
        ChartPlacement(
            name=names[c],
            uv_min=(float(uv_min_c2[c, 0]), float(uv_min_c2[c, 1])),
            uv_max=(float(uv_max_c2[c, 0]), float(uv_max_c2[c, 1])),
            rotation=int(rot[c]),
            offset=(float(offsets[c, 0]), float(offsets[c, 1])),
        )
        for c in range(n)
    )
    fill = float(np.sum(uv_area_c) * best_s**2 / side**2)
    return Layout(resolution=resolution, px_per_uv=float(best_s), padding=float(padding),
                  charts=placements, fill_ratio=fill)


def layout_mesh_charts(
    mesh: UVMesh,
    face_chart_f: np.ndarray,
    names: list[str],
    resolution: int,
    padding: float,
    rotations: np.ndarray | None = None,
) -> Layout:
    """Pack the charts of ``mesh`` (as given by :func:`mesh_charts`) on the canvas.

    Raises:
        ValueError: a chart of zero UV area (named), or charts that cannot be packed.
    """
    try:
        uv_min, uv_max, area = chart_uv_stats(mesh, face_chart_f, len(names))
    except ValueError as exc:
        # name the chart instead of numbering it
        msg = str(exc)
        for c, name in enumerate(names):
            msg = msg.replace(f"chart {c} ", f"chart '{name}' ")
        raise ValueError(msg) from exc
    return pack_charts(uv_min, uv_max, area, names, resolution, padding, rotations)

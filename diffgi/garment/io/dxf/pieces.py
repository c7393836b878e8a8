"""Mirrored pieces: the mirrored copy of a piece cut as a pair, a piece cut on the fold unfolded along its
mirror line, and the half of an unfolded piece that a CAD file stores.

Coordinates are pattern centimetres; outlines counter-clockwise in and out.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from diffgi.garment.pattern import Edge, Panel

Point = tuple[float, float]


def _reflector(p0: Point, p1: Point):
    """The reflection across the line through ``p0`` and ``p1``, as a function of ``(..., 2)`` arrays."""
    p = np.asarray(p0, dtype=np.float64)
    u = np.asarray(p1, dtype=np.float64) - p
    n = float(np.linalg.norm(u))
    if n == 0:
        raise ValueError("a mirror line with coincident ends")
    u = u / n

    def reflect(x) -> np.ndarray:
        d = np.asarray(x, dtype=np.float64) - p
        return p + 2 * (d @ u)[..., None] * u - d

    return reflect


def _pt(x) -> Point:
    return (float(x[0]), float(x[1]))


def _flipped(e: Edge, reflect) -> Edge:
    """Edge ``e`` run backwards and reflected (which keeps an arc's side: both flip it)."""
    ctrl = tuple(_pt(reflect(c)) for c in reversed(e.controls))
    return Edge(e.kind, ctrl, e.arc)


def distance_to_line(points_n2, p0: Point, p1: Point) -> np.ndarray:
    """``(N,)`` distances (cm) of points to the infinite line through ``p0`` and ``p1``."""
    p, q = np.asarray(p0, float), np.asarray(p1, float)
    u = (q - p) / max(float(np.linalg.norm(q - p)), 1e-300)
    d = np.asarray(points_n2, float).reshape(-1, 2) - p
    return np.abs(d[:, 0] * u[1] - d[:, 1] * u[0])


def mirrored_copy(panel: Panel, name: str) -> Panel:
    """The piece's mirror image (left for right) beside it, counter-clockwise, named ``name``.

    It is reflected across the vertical line through the middle of its box, so it occupies the same place; the
    copy records the piece it mirrors in ``mirror_of``.
    """
    xs = np.asarray(panel.vertices)[:, 0]
    cx = 0.5 * (xs.min() + xs.max())
    reflect = _reflector((cx, 0.0), (cx, 1.0))
    n = len(panel.vertices)
    verts = tuple(_pt(reflect(panel.vertices[(n - i) % n])) for i in range(n))
    edges = tuple(_flipped(panel.edges[n - 1 - j], reflect) for j in range(n))
    return replace(
        panel, name=name, vertices=verts, edges=edges,
        notches=tuple((n - 1 - k, 1.0 - t) for k, t in panel.notches),
        grain_line=None if panel.grain_line is None else (_pt(reflect(panel.grain_line[0])),
                                                          _pt(reflect(panel.grain_line[1]))),
        internal_lines=tuple(tuple(_pt(reflect(q)) for q in line) for line in panel.internal_lines),
        drill_holes=tuple(_pt(reflect(q)) for q in panel.drill_holes),
        mirror_line=None if panel.mirror_line is None else (_pt(reflect(panel.mirror_line[0])),
                                                            _pt(reflect(panel.mirror_line[1]))),
        mirror_of=panel.name, quantity=1,
    )


def fold_edge(panel: Panel, tol: float = 0.05) -> int | None:
    """The straight edge of the panel that lies on its mirror line (within ``tol`` cm), or ``None``."""
    if panel.mirror_line is None:
        return None
    v = np.asarray(panel.vertices, dtype=np.float64)
    on = distance_to_line(v, *panel.mirror_line) <= tol
    n = len(v)
    for k in range(n):
        if on[k] and on[(k + 1) % n] and panel.edges[k].kind == "line":
            return k
    return None


def unfold(panel: Panel, tol: float = 0.05) -> Panel | None:
    """The whole piece of a half cut on the fold: the half and its reflection across the mirror line, joined
    along the fold edge (which disappears). ``None`` when no straight edge lies on the mirror line.

    Vertex 0 of the result is the fold edge's far end, and vertices ``0 .. n - 1`` (``n`` those of the half) are
    the half as it was; :func:`half` takes them back.
    """
    f = fold_edge(panel, tol)
    if f is None:
        return None
    reflect = _reflector(*panel.mirror_line)
    n = len(panel.vertices)
    v = [panel.vertices[(f + j) % n] for j in range(1, n + 1)]  # B = v[f+1] ... A = v[f]
    e = [panel.edges[(f + j) % n] for j in range(1, n)]
    back_v = [_pt(reflect(panel.vertices[(f - j) % n])) for j in range(1, n - 1)]  # R(v[f-1]) ... R(v[f+2])
    back_e = [_flipped(panel.edges[(f - j) % n], reflect) for j in range(1, n)]
    on_line = distance_to_line(np.asarray(panel.drill_holes).reshape(-1, 2), *panel.mirror_line) <= tol
    notches = []
    for k, t in panel.notches:
        j = (k - f) % n
        if j == 0:
            continue  # on the fold
        notches += [(j - 1, t), (n - 1 + (n - 1 - j), 1.0 - t)]
    return replace(
        panel, vertices=tuple(v) + tuple(back_v), edges=tuple(e) + tuple(back_e), notches=tuple(notches),
        internal_lines=panel.internal_lines + tuple(tuple(_pt(reflect(q)) for q in line)
                                                    for line in panel.internal_lines),
        drill_holes=panel.drill_holes + tuple(_pt(reflect(q)) for q, on in zip(panel.drill_holes, on_line,
                                                                                 strict=True) if not on),
    )


def half(panel: Panel, tol: float = 0.05) -> Panel | None:
    """The half of a piece symmetric about its mirror line that a CAD file stores (the fold edge closing it), or
    ``None`` when the panel is not symmetric about that line (within ``tol`` cm) or the line does not cut it in
    two at two of its vertices."""
    if panel.mirror_line is None:
        return None
    v = np.asarray(panel.vertices, dtype=np.float64)
    on = np.flatnonzero(distance_to_line(v, *panel.mirror_line) <= tol)
    if len(on) != 2:
        return None
    a, b = int(on[0]), int(on[1])
    n = len(v)
    keep = list(range(a, b + 1))
    other = [(b + j) % n for j in range(0, n - len(keep) + 2)]  # b .. a the other way round
    reflect = _reflector(*panel.mirror_line)
    mine = np.concatenate([panel.edge_points(k, 0.5) for k in keep[:-1]])
    theirs = np.concatenate([panel.edge_points(k % n, 0.5) for k in other[:-1]])
    from scipy.spatial import cKDTree

    if len(mine) == 0 or cKDTree(reflect(theirs)).query(mine)[0].max() > tol:
        return None
    verts = tuple(panel.vertices[k] for k in keep)
    edges = tuple(panel.edges[k] for k in keep[:-1]) + (Edge(),)
    m = len(keep) - 1
    notches = tuple((k - a, t) for k, t in panel.notches if a <= k < b)
    holes = tuple(q for q in panel.drill_holes if _side(q, panel.mirror_line) * _side(
        panel.vertices[keep[1]], panel.mirror_line) >= 0)
    lines = panel.internal_lines[: len(panel.internal_lines) // 2] if m else ()
    return replace(panel, vertices=verts, edges=edges, notches=notches, drill_holes=holes, internal_lines=lines)


def _side(q: Point, line) -> float:
    (x0, y0), (x1, y1) = line
    return float(np.sign((x1 - x0) * (q[1] - y0) - (y1 - y0) * (q[0] - x0)))

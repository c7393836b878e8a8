"""Outlines from the entities CAD systems write: any mix of lines, polylines (with bulges), arcs, circles,
ellipses and splines, chained end to end into closed loops; corners from turn points or from the geometry.

All functions work in the file's own units (the caller scales to centimetres afterwards) on ``(N, 2)`` float64
arrays.
"""

from __future__ import annotations

import numpy as np

CORNER_ANGLE_DEG = 25.0  # a boundary vertex whose direction turns more than this is a corner (without turn points)
MAX_POINTS = 200_000  # points of one flattened entity, and of one outline


def entity_points(entity, flatness: float) -> np.ndarray | None:
    """``(N, 2)`` points along a curve entity (its own vertices kept, curves flattened to ``flatness``).

    Returns ``None`` for entities that are not curves (texts, points, inserts...).
    """
    from ezdxf import path as ezpath

    kind = entity.dxftype()
    if kind not in ("LINE", "LWPOLYLINE", "POLYLINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE"):
        return None
    if kind == "POLYLINE" and not entity.is_2d_polyline:
        return None
    p = ezpath.make_path(entity)
    pts = np.array([(v.x, v.y) for v in p.flattening(flatness, segments=4)], dtype=np.float64).reshape(-1, 2)
    if len(pts) > MAX_POINTS:
        raise ValueError(f"a {kind} entity flattens to more than {MAX_POINTS} points")
    if kind in ("LWPOLYLINE", "POLYLINE") and entity.is_closed and len(pts) and not np.allclose(pts[0], pts[-1]):
        pts = np.concatenate([pts, pts[:1]])
    return pts if np.isfinite(pts).all() else None


def _dedupe(points_n2: np.ndarray, tol: float) -> np.ndarray:
    """Drop points within ``tol`` of the previous one."""
    if len(points_n2) < 2:
        return points_n2
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points_n2, axis=0), axis=1) > tol])
    return points_n2[keep]


def chain(pieces: list[np.ndarray], tol: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Join open point runs end to end (each may be reversed) into closed loops.

    Args:
        pieces: ``(N_i, 2)`` runs of points, in any order and direction; a run whose ends meet is a loop itself.
        tol: ends closer than this meet.

    Returns:
        ``(loops, left)``: closed loops (first point not repeated) and the runs that close no loop.
    """
    runs = [_dedupe(p, tol * 1e-3) for p in pieces if len(p) >= 2]
    loops, left = [], []
    unused = sorted(range(len(runs)), key=lambda i: -len(runs[i]))
    while unused:
        cur = runs[unused.pop(0)]
        while True:
            if len(cur) > 3 and np.linalg.norm(cur[0] - cur[-1]) <= tol:
                loops.append(cur[:-1])
                break
            if not unused:
                left.append(cur)
                break
            ends = np.array([[runs[i][0], runs[i][-1]] for i in unused])  # (U, 2, 2)
            d = np.linalg.norm(ends - cur[-1], axis=2)
            j, side = np.unravel_index(int(d.argmin()), d.shape)
            if d[j, side] > tol:
                left.append(cur)
                break
            nxt = runs[unused.pop(int(j))]
            nxt = nxt if side == 0 else nxt[::-1]
            cur = np.concatenate([cur, nxt[1:]])
            if len(cur) > MAX_POINTS:
                raise ValueError(f"an outline of more than {MAX_POINTS} points")
    return loops, left


def signed_area(loop_n2: np.ndarray) -> float:
    """Shoelace area (positive when counter-clockwise)."""
    x, y = loop_n2[:, 0], loop_n2[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def turning_angles(loop_n2: np.ndarray) -> np.ndarray:
    """``(N,)`` absolute turning angle (degrees) at each vertex of a closed loop."""
    d_in = loop_n2 - np.roll(loop_n2, 1, axis=0)
    d_out = np.roll(loop_n2, -1, axis=0) - loop_n2
    cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    dot = (d_in * d_out).sum(axis=1)
    return np.degrees(np.abs(np.arctan2(cross, dot)))


def geometric_corners(loop_n2: np.ndarray, exclude: np.ndarray | None = None) -> np.ndarray:
    """Indices of the vertices where the outline turns by more than :data:`CORNER_ANGLE_DEG`.

    ``exclude`` (boolean per vertex) marks vertices that are never corners (curve points). A smooth outline with
    fewer than three such turns gets corners at (near) thirds of its length, so that it still has three edges.
    """
    ang = turning_angles(loop_n2)
    if exclude is not None:
        ang = np.where(exclude, 0.0, ang)
    idx = np.flatnonzero(ang > CORNER_ANGLE_DEG)
    if len(idx) >= 3:
        return idx
    seg = np.linalg.norm(np.diff(np.concatenate([loop_n2, loop_n2[:1]]), axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])[:-1]
    start = s[idx[0]] if len(idx) else 0.0
    extra = [int(np.argmin(np.abs((s - start) % s[-1] - f * (s[-1] + seg[-1])))) for f in (0.0, 1 / 3, 2 / 3)]
    return np.unique(np.concatenate([idx, extra])).astype(np.int64)


def snap_marks(loop_n2: np.ndarray, marks_m2: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Put marks (turn or curve points) onto the loop: the loop with a vertex at every mark within ``tol`` of it.

    Returns:
        ``(loop, index)``: the loop with vertices inserted where a mark falls inside a segment, and for each mark
        the index of its vertex (``-1`` for marks farther than ``tol`` from the loop).
    """
    from scipy.spatial import cKDTree

    if len(marks_m2) == 0 or len(loop_n2) == 0:
        return loop_n2, np.full(len(marks_m2), -1, dtype=np.int64)
    a = loop_n2
    b = np.roll(loop_n2, -1, axis=0)
    ab = b - a
    inserts: list[tuple[int, float, np.ndarray]] = []
    hit = np.full(len(marks_m2), -1, dtype=np.int64)
    tree = cKDTree(loop_n2)
    near_d, near_i = tree.query(marks_m2, k=1)
    # segment candidates: the segments at the nearest vertex (a mark on a long segment may be far from both
    # ends, so also search every segment for those not on a vertex)
    for m, q in enumerate(marks_m2):
        if near_d[m] <= tol:
            hit[m] = near_i[m]
            continue
        t = np.clip(((q - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0.0, 1.0)
        dist = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
        k = int(dist.argmin())
        if dist[k] <= tol:
            inserts.append((k, float(t[k]), m))
    if not inserts:
        return loop_n2, hit
    out, index_of = [], {}
    by_seg: dict[int, list[tuple[float, int]]] = {}
    for k, t, m in inserts:
        by_seg.setdefault(k, []).append((t, m))
    old_to_new = np.zeros(len(loop_n2), dtype=np.int64)
    for i in range(len(loop_n2)):
        old_to_new[i] = len(out)
        out.append(loop_n2[i])
        for t, m in sorted(by_seg.get(i, [])):
            index_of[m] = len(out)
            out.append(a[i] + t * ab[i])
    hit = np.where(hit >= 0, old_to_new[np.maximum(hit, 0)], -1)
    for m, i in index_of.items():
        hit[m] = i
    return np.asarray(out), hit


def nearest_on_loop(loop_n2: np.ndarray, corners: np.ndarray, q: np.ndarray) -> tuple[int, float, float]:
    """``(edge, fraction along it, distance)`` of the point of the loop nearest ``q``; edge ``k`` runs from
    corner ``k`` to corner ``k + 1``."""
    a = loop_n2
    ab = np.roll(loop_n2, -1, axis=0) - a
    t = np.clip(((q - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
    i = int(dist.argmin())
    seg = np.linalg.norm(ab, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each vertex (and the closing one)
    at = s[i] + t[i] * seg[i]
    cs = s[corners]
    k = int(np.searchsorted(cs, at, side="right") - 1) % len(corners)
    start = cs[k]
    end = cs[k + 1] if k + 1 < len(corners) else s[-1] + cs[0]
    at = at if at >= start else at + s[-1]
    return k, float(np.clip((at - start) / max(end - start, 1e-300), 0.0, 1.0)), float(dist[i])

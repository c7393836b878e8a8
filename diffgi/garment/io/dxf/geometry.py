"""Outlines from the entities CAD systems write: any mix of lines, polylines (with bulges), arcs, circles,
ellipses and splines, chained end to end into closed loops; corners from turn points or from the geometry.

All functions work in the file's own units (the caller scales to centimetres afterwards) on ``(N, 2)`` float64
arrays.
"""

from __future__ import annotations

import itertools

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
    flat = itertools.islice(p.flattening(flatness, segments=4), MAX_POINTS + 1)  # a huge arc never ends otherwise
    pts = np.array([(v.x, v.y) for v in flat], dtype=np.float64).reshape(-1, 2)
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


def nearest_segments(loop_n2: np.ndarray, points_q2: np.ndarray, within: float) -> tuple[np.ndarray, ...]:
    """For each point, the nearest segment of the closed loop (segment ``i`` runs from vertex ``i`` to ``i + 1``)
    among those closer than ``within``: ``(segment, fraction along it, distance)``, segment ``-1`` (distance
    ``inf``) where none is.

    A point within ``within`` of a segment lies within (half its length + ``within``) of its midpoint: the few
    long segments are checked for every point, the others through a ball search, so the cost grows with the
    points and segments, not their product.
    """
    from scipy.spatial import cKDTree

    a = loop_n2
    ab = np.roll(loop_n2, -1, axis=0) - a
    seg_len = np.linalg.norm(ab, axis=1)
    long_seg = seg_len > 4.0 * max(float(np.percentile(seg_len, 95)), 1e-12)
    short = np.flatnonzero(~long_seg)
    always = np.flatnonzero(long_seg)
    reach = (float(seg_len[short].max()) / 2 if len(short) else 0.0) + within
    tree = cKDTree(a[short] + 0.5 * ab[short]) if len(short) else None
    seg = np.full(len(points_q2), -1, dtype=np.int64)
    frac = np.zeros(len(points_q2))
    dist = np.full(len(points_q2), np.inf)
    for m, q in enumerate(points_q2):
        cand = always if tree is None else np.concatenate([always, short[tree.query_ball_point(q, reach)]])
        if len(cand) == 0:
            continue
        sa, sab = a[cand], ab[cand]
        t = np.clip(((q - sa) * sab).sum(axis=1) / np.maximum((sab * sab).sum(axis=1), 1e-300), 0.0, 1.0)
        d = np.linalg.norm(sa + t[:, None] * sab - q, axis=1)
        j = int(d.argmin())
        if d[j] <= within:
            seg[m], frac[m], dist[m] = cand[j], t[j], d[j]
    return seg, frac, dist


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
    ab = np.roll(loop_n2, -1, axis=0) - a
    hit = np.full(len(marks_m2), -1, dtype=np.int64)
    near_d, near_i = cKDTree(loop_n2).query(marks_m2, k=1)
    on_vertex = near_d <= tol
    hit[on_vertex] = near_i[on_vertex]
    off = np.flatnonzero(~on_vertex)
    inserts: list[tuple[int, float, int]] = []
    if len(off):
        seg, frac, _ = nearest_segments(loop_n2, marks_m2[off], tol)
        inserts = [(int(k), float(t), int(m)) for k, t, m in zip(seg, frac, off, strict=True) if k >= 0]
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


def nearest_on_loop(loop_n2: np.ndarray, corners: np.ndarray, points_q2: np.ndarray,
                    within: float) -> list[tuple[int, float, float]]:
    """For each point, ``(edge, fraction along it, distance)`` of the nearest point of the loop closer than
    ``within`` (edge ``-1`` where there is none); edge ``k`` runs from corner ``k`` to corner ``k + 1``."""
    seg_i, t_i, d_i = nearest_segments(loop_n2, points_q2, within)
    ab = np.roll(loop_n2, -1, axis=0) - loop_n2
    seg = np.linalg.norm(ab, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each vertex (and the closing one)
    cs = s[corners]
    out = []
    for i, t, d in zip(seg_i, t_i, d_i, strict=True):
        if i < 0:
            out.append((-1, 0.0, float("inf")))
            continue
        at = s[i] + t * seg[i]
        k = int(np.searchsorted(cs, at, side="right") - 1) % len(corners)
        start = cs[k]
        end = cs[k + 1] if k + 1 < len(corners) else s[-1] + cs[0]
        at = at if at >= start else at + s[-1]
        out.append((k, float(np.clip((at - start) / max(end - start, 1e-300), 0.0, 1.0)), float(d)))
    return out

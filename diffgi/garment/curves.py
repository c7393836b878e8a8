"""Sampling of pattern edge curves: straight, quadratic and cubic Bezier, circular arc, polyline, and a smooth
spline through given points (how CAD files give curves: the curve points between two turn points).

Coordinates are 2D pattern centimetres with ``y`` up.
"""

from __future__ import annotations

from math import comb

import numpy as np

KINDS = ("line", "quadratic", "cubic", "arc", "polyline", "spline")


def bezier(ctrl_k2: np.ndarray, t_n: np.ndarray) -> np.ndarray:
    """``(n, 2)`` points of the Bezier curve with control polygon ``ctrl_k2`` at parameters ``t_n``."""
    n = len(ctrl_k2) - 1
    return sum(comb(n, k) * ((1 - t_n) ** (n - k) * t_n**k)[:, None] * ctrl_k2[k] for k in range(n + 1))


def arc_centre(a: np.ndarray, b: np.ndarray, radius: float, large: bool, right: bool) -> tuple[np.ndarray, float]:
    """Centre and (possibly enlarged) radius of the SVG-style arc from ``a`` to ``b``.

    ``right`` puts the bulge on the right of ``a -> b`` (the arc runs clockwise);
    ``large`` takes the longer of the two arcs.
    """
    chord = b - a
    half = float(np.linalg.norm(chord)) / 2
    if half == 0:
        raise ValueError("a circular edge has coincident ends")
    radius = max(float(radius), half)
    left = np.array([-chord[1], chord[0]]) / (2 * half)
    h = np.sqrt(max(radius**2 - half**2, 0.0))
    # a small arc bulges away from its centre, a large one towards it
    side = 1.0 if right != large else -1.0  # +1: centre on the left of a -> b
    return (a + b) / 2 + side * h * left, radius


def arc(a: np.ndarray, b: np.ndarray, radius: float, large: bool, right: bool, t_n: np.ndarray) -> np.ndarray:
    """``(n, 2)`` points of the arc from ``a`` to ``b`` at parameters ``t_n`` in [0, 1]."""
    centre, radius = arc_centre(a, b, radius, large, right)
    a0 = np.arctan2(a[1] - centre[1], a[0] - centre[0])
    a1 = np.arctan2(b[1] - centre[1], b[0] - centre[0])
    sweep = (a1 - a0) % (2 * np.pi)  # counter-clockwise
    if (sweep > np.pi) != large:
        sweep -= 2 * np.pi  # the other way round (clockwise), which has the asked-for length
    ang = a0 + sweep * t_n
    return centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def catmull_rom(points_k2: np.ndarray, step: float) -> np.ndarray:
    """``(n, 2)`` points of the centripetal Catmull-Rom spline through ``points_k2`` (all of them, in order).

    The centripetal form never forms cusps or loops within a segment; the ends continue the first and last
    segments straight. Each segment is sampled about ``step`` apart.
    """
    p = np.asarray(points_k2, dtype=np.float64)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-12])
    p = p[keep]
    if len(p) < 3:
        return p
    ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    p0, p1, p2, p3 = ext[:-3], ext[1:-2], ext[2:-1], ext[3:]  # (S, 2) for the S segments p1 -> p2
    d01, d12, d23 = (np.linalg.norm(b - a, axis=1) for a, b in ((p0, p1), (p1, p2), (p2, p3)))
    t1 = np.sqrt(d01)
    t2 = t1 + np.sqrt(d12)
    t3 = t2 + np.sqrt(d23)
    n = np.maximum(np.ceil(d12 / step).astype(np.int64), 1)  # samples per segment, its start left out
    seg = np.repeat(np.arange(len(n)), n)
    frac = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n) + 1) / n[seg]
    t1, t2, t3 = t1[seg, None], t2[seg, None], t3[seg, None]
    t = t1 + frac[:, None] * (t2 - t1)
    p0, p1, p2, p3 = p0[seg], p1[seg], p2[seg], p3[seg]
    a1 = ((t1 - t) * p0 + t * p1) / t1
    a2 = ((t2 - t) * p1 + (t - t1) * p2) / (t2 - t1)
    a3 = ((t3 - t) * p2 + (t - t2) * p3) / (t3 - t2)
    b1 = ((t2 - t) * a1 + t * a2) / t2
    b2 = ((t3 - t) * a2 + (t - t1) * a3) / (t3 - t1)
    return np.concatenate([p[:1], ((t2 - t) * b1 + (t - t1) * b2) / (t2 - t1)])


def sample(
    kind: str, a: np.ndarray, b: np.ndarray, controls: np.ndarray, arc_params: tuple | None, step: float
) -> np.ndarray:
    """Points of one edge from ``a`` to ``b`` (both included), about ``step`` cm apart.

    Raises:
        ValueError: unknown kind, or controls that do not fit it.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    controls = np.asarray(controls, dtype=np.float64).reshape(-1, 2)
    if kind == "line":
        return np.stack([a, b])
    if kind == "polyline":
        return np.concatenate([a[None], controls, b[None]])
    if kind == "spline":
        return catmull_rom(np.concatenate([a[None], controls, b[None]]), step)
    if kind in ("quadratic", "cubic"):
        need = 1 if kind == "quadratic" else 2
        if len(controls) != need:
            raise ValueError(f"a {kind} edge needs {need} control point(s), got {len(controls)}")
        ctrl = np.concatenate([a[None], controls, b[None]])
        length = np.linalg.norm(np.diff(ctrl, axis=0), axis=1).sum()
        n = max(int(np.ceil(length / step)), 2)
        return bezier(ctrl, np.linspace(0.0, 1.0, n + 1))
    if kind == "arc":
        if arc_params is None or len(arc_params) != 3:
            raise ValueError("an arc edge needs (radius, large_arc, right)")
        centre, radius = arc_centre(a, b, *arc_params)
        approx = np.pi * radius if arc_params[1] else np.linalg.norm(b - a) * 1.6
        n = max(int(np.ceil(approx / step)), 4)
        return arc(a, b, *arc_params, np.linspace(0.0, 1.0, n + 1))
    raise ValueError(f"unknown edge kind {kind!r}; expected one of {', '.join(KINDS)}")


def polyline_length(points_n2: np.ndarray) -> float:
    """Length of an open polyline."""
    return float(np.linalg.norm(np.diff(points_n2, axis=0), axis=1).sum())


def resample(points_n2: np.ndarray, t_m: np.ndarray) -> np.ndarray:
    """Points at arc-length fractions ``t_m`` (0..1) along an open polyline."""
    seg = np.linalg.norm(np.diff(points_n2, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1] if s[-1] > 0 else 1.0
    target = np.clip(t_m, 0, 1) * total
    return np.stack([np.interp(target, s, points_n2[:, k]) for k in range(2)], axis=1)

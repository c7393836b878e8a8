"""Trousers from shorts to full length, slim to wide or flared, with or without cuffs (cm)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment import curves
from diffgi.garment.designs.outline import Garment, Outline, lowest_edge, of_pattern
from diffgi.garment.pattern import Edge
from diffgi.garment.templates import Body, Design, trousers

# circumference at a full-length hem: a hem must pass round the foot it rests on (a 31 cm slim hem crumples there)
WIDTHS = {"slim": (35.0, 39.0), "straight": (40.0, 48.0), "wide": (50.0, 64.0), "flared": (50.0, 66.0)}
KNEE = (40.0, 46.0)  # a flared leg's circumference at the knee (cm): the knee's own is about 36
KNEE_HEIGHT = 0.55  # the knee's height above the floor, a share of the inseam
FLARED_HEM_LIFT_CM = 3.0  # a full-length flared leg ends this much higher (6 cm above the floor)
# named as legs: shorts are not long enough for the arrangement to tell them from a skirt by their shape
LEGS = ("left_leg_front", "left_leg_back", "right_leg_front", "right_leg_back")


@dataclass(frozen=True)
class TrouserDesign:
    """What shapes trousers: ``length``, the share of the full outseam kept (0.3 shorts .. 1 full length); ``fit``
    (:data:`WIDTHS`) and ``hem``, the circumference at a full-length hem; ``ease`` over the hip; ``knee``, a flared
    leg's circumference at the knee (the leg narrows to it, then flares to ``hem``); ``cuff``, the height of a cuff
    band round each hem (0: none) (cm)."""

    length: float = 1.0
    fit: str = "straight"
    hem: float = 42.0
    ease: float = 10.0
    knee: float = 40.0
    cuff: float = 0.0

    @classmethod
    def sample(cls, rng: np.random.Generator) -> TrouserDesign:
        fit = tuple(WIDTHS)[int(rng.integers(len(WIDTHS)))]
        length = float(rng.choice([rng.uniform(0.3, 0.45), rng.uniform(0.55, 0.75), rng.uniform(0.85, 1.0)],
                                  p=(0.3, 0.2, 0.5)))
        if fit == "flared":  # a flare starts at the knee: long legs only
            length = float(rng.uniform(0.9, 1.0))
        hem, ease = float(rng.uniform(*WIDTHS[fit])), float(rng.uniform(8.0, 14.0))
        knee = float(rng.uniform(*KNEE)) if fit == "flared" else cls.knee
        cuff = float(rng.uniform(3.0, 6.0)) if fit in ("slim", "straight") and rng.random() < 0.3 else 0.0
        return cls(length=length, fit=fit, hem=hem, ease=ease, knee=knee, cuff=cuff)


def _crossing(p0: np.ndarray, edge: Edge, p2: np.ndarray, y: float) -> tuple[float, np.ndarray]:
    """Where the edge from ``p0`` to ``p2`` (straight or quadratic) crosses height ``y``: ``(t, point)``."""
    if edge.kind == "quadratic":
        p1 = np.asarray(edge.controls[0])
        a, b, c = p0[1] - 2 * p1[1] + p2[1], 2 * (p1[1] - p0[1]), p0[1] - y
        roots = np.roots([a, b, c]) if abs(a) > 1e-9 else np.array([-c / b])
        t = float(next(r.real for r in roots if abs(r.imag) < 1e-9 and -1e-9 <= r.real <= 1 + 1e-9))
        return t, (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2
    t = (y - p0[1]) / (p2[1] - p0[1])
    return float(t), p0 + t * (p2 - p0)


def cut_hem(o: Outline, y: float) -> None:
    """Move the hem of ``o`` (its lowest edge) up to height ``y``, cutting the two edges beside it there."""
    n = len(o.corners)
    k = o.names.index(lowest_edge(o))
    prev, nxt = (k - 1) % n, (k + 1) % n
    v = [np.asarray(c, float) for c in o.corners]
    # the edge before the hem runs from corner prev to corner k: keep its part [0, t] above the cut
    t, pk = _crossing(v[prev], o.edges[prev], v[k], y)
    if o.edges[prev].kind == "quadratic":
        p1 = np.asarray(o.edges[prev].controls[0])
        o.edges[prev] = Edge("quadratic", (tuple(float(c) for c in (1 - t) * v[prev] + t * p1),))
    # the edge after the hem runs from corner k + 1: keep its part [s, 1]
    s, pn = _crossing(v[nxt], o.edges[nxt], v[(nxt + 1) % n], y)
    if o.edges[nxt].kind == "quadratic":
        p1 = np.asarray(o.edges[nxt].controls[0])
        o.edges[nxt] = Edge("quadratic", (tuple(float(c) for c in (1 - s) * p1 + s * v[(nxt + 1) % n]),))
    o.corners[k] = (float(pk[0]), float(pk[1]))
    o.corners[nxt] = (float(pn[0]), float(pn[1]))


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def flare(o: Outline, crotch_y: float, knee_y: float, knee_width: float, hem_width: float) -> None:
    """Reshape the leg ``o`` below the crotch (height ``crotch_y``): its two seams move in smoothly until the leg
    is ``knee_width`` wide at ``knee_y``, then out (by the square of the depth below the knee) until its hem is
    ``hem_width`` wide (cm). Both seams become polylines (1 cm steps); what lies above the crotch is unchanged."""
    n = len(o.corners)
    k = o.names.index(lowest_edge(o))
    v = [np.asarray(c, float) for c in o.corners]
    a, b = v[k], v[(k + 1) % n]
    hem_y = min(a[1], b[1])
    if knee_y - hem_y <= 1.0 or crotch_y - knee_y <= 1.0:
        return
    panel = o.panel()
    seams = {((k - 1) % n): (-1, np.sign(a[0] - b[0])), ((k + 1) % n): (0, np.sign(b[0] - a[0]))}
    pts = {e: curves.resample(panel.edge_points(e, 0.5), np.linspace(0.0, 1.0, int(panel.edge_length(e)) + 2))
           for e in seams}  # about 1 cm apart (a straight edge's own points are its two ends)

    def x_at(e: int, y: float) -> float:
        q = pts[e][np.argsort(pts[e][:, 1])]
        return float(np.interp(y, q[:, 1], q[:, 0]))

    width_at_knee = abs(x_at((k - 1) % n, knee_y) - x_at((k + 1) % n, knee_y))
    width_at_hem = float(np.linalg.norm(b - a))
    narrow = (width_at_knee - knee_width) / 2  # each seam moves in this far at the knee
    wide = (hem_width - width_at_hem) / 2 + narrow  # and from there out this far more at the hem
    for e, (end, away) in seams.items():
        q = pts[e]
        above = _smoothstep((crotch_y - q[:, 1]) / (crotch_y - knee_y))
        below = np.clip((knee_y - q[:, 1]) / (knee_y - hem_y), 0.0, 1.0) ** 2
        q[:, 0] += away * (-narrow * above + wide * below)
        o.edges[e] = Edge("polyline", tuple((float(x), float(y)) for x, y in q[1:-1]))
        corner = k if end == -1 else (k + 1) % n
        o.corners[corner] = (float(q[end][0]), float(q[end][1]))


def trouser_garment(body: Body, t: TrouserDesign) -> Garment:
    """Trousers (panels :data:`LEGS`) cut to ``t.length``, flared below the knee (``t.fit == "flared"``), with
    cuff bands ``left_cuff_leg``, ``right_cuff_leg`` when ``t.cuff`` > 0."""
    from diffgi.garment.designs.tops import add_band

    flared = t.fit == "flared"
    g = of_pattern(trousers(body, Design(ease=t.ease, trouser_hem=t.hem)))
    g.rename({"left_f": LEGS[0], "left_b": LEGS[1], "right_f": LEGS[2], "right_b": LEGS[3]})
    top = max(max(c[1] for c in g.outlines[leg].corners) for leg in LEGS)
    # a cuff hangs below the hem: a full-length leg is shortened by it (the legs' y = 0 is 3 cm above the floor)
    cut = max(top - max(t.length * top, body.waist_height - body.inseam + 6.0), t.cuff)  # shorts cover the crotch
    if flared:  # a flared hem ends higher: hung from a jumpsuit's shoulders, 3 of 16 reached the floor
        cut = max(cut, FLARED_HEM_LIFT_CM)
    if cut > 1e-3:
        for leg in LEGS:
            cut_hem(g.outlines[leg], cut)
    if flared:
        crotch_y = top - (body.waist_height - body.inseam)
        knee_y = top - (body.waist_height - KNEE_HEIGHT * body.inseam)
        for leg in LEGS:
            flare(g.outlines[leg], crotch_y, knee_y, t.knee / 2, t.hem / 2)
    if t.cuff > 0:
        for side in ("left", "right"):
            front, back = f"{side}_leg_front", f"{side}_leg_back"
            add_band(g, f"{side}_cuff_leg", [(front, lowest_edge(g.outlines[front])),
                                             (back, lowest_edge(g.outlines[back]))], t.cuff)
    return g


def waist_edges(g: Garment) -> list[tuple[str, str]]:
    """The trousers' waist edges (the highest edge of each leg): right front, left front, left back, right back
    (in the order a bodice's front hem, then back hem, meets them from ``-x`` to ``+x``)."""
    def top(leg: str) -> str:
        o = g.outlines[leg]
        y = np.array([c[1] for c in o.corners])
        return o.names[int(np.argmax(y + np.roll(y, -1)))]

    return [(leg, top(leg)) for leg in (LEGS[2], LEGS[0], LEGS[1], LEGS[3])]

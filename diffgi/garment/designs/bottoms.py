"""Trousers from shorts to full length, slim to wide (cm)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.designs.outline import Garment, Outline, lowest_edge, of_pattern
from diffgi.garment.pattern import Edge
from diffgi.garment.templates import Body, Design, trousers

# circumference at a full-length hem: a hem must pass round the foot it rests on (a 31 cm slim hem crumples there)
WIDTHS = {"slim": (35.0, 39.0), "straight": (40.0, 48.0), "wide": (50.0, 64.0)}
# named as legs: shorts are not long enough for the arrangement to tell them from a skirt by their shape
LEGS = ("left_leg_front", "left_leg_back", "right_leg_front", "right_leg_back")


@dataclass(frozen=True)
class TrouserDesign:
    """What shapes trousers: ``length``, the share of the full outseam kept (0.3 shorts .. 1 full length); ``fit``
    (:data:`WIDTHS`) and ``hem``, the circumference at a full-length hem; ``ease`` over the hip (cm)."""

    length: float = 1.0
    fit: str = "straight"
    hem: float = 42.0
    ease: float = 10.0

    @classmethod
    def sample(cls, rng: np.random.Generator) -> TrouserDesign:
        fit = tuple(WIDTHS)[int(rng.integers(len(WIDTHS)))]
        length = float(rng.choice([rng.uniform(0.3, 0.45), rng.uniform(0.55, 0.75), rng.uniform(0.85, 1.0)],
                                  p=(0.3, 0.2, 0.5)))
        return cls(length=length, fit=fit, hem=float(rng.uniform(*WIDTHS[fit])), ease=float(rng.uniform(8.0, 14.0)))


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


def trouser_garment(body: Body, t: TrouserDesign) -> Garment:
    """Trousers (panels :data:`LEGS`) cut to ``t.length``."""
    g = of_pattern(trousers(body, Design(ease=t.ease, trouser_hem=t.hem)))
    g.rename({"left_f": LEGS[0], "left_b": LEGS[1], "right_f": LEGS[2], "right_b": LEGS[3]})
    if t.length < 0.999:
        top = max(max(c[1] for c in g.outlines[leg].corners) for leg in LEGS)
        crotch = body.waist_height - body.inseam  # the rise: the legs start this far below the waist
        keep = max(t.length * top, crotch + 6.0)
        for leg in LEGS:
            cut_hem(g.outlines[leg], top - keep)
    return g


def waist_edges(g: Garment) -> list[tuple[str, str]]:
    """The trousers' waist edges (the highest edge of each leg): right front, left front, left back, right back
    (in the order a bodice's front hem, then back hem, meets them from ``-x`` to ``+x``)."""
    def top(leg: str) -> str:
        o = g.outlines[leg]
        y = np.array([c[1] for c in o.corners])
        return o.names[int(np.argmax(y + np.roll(y, -1)))]

    return [(leg, top(leg)) for leg in (LEGS[2], LEGS[0], LEGS[1], LEGS[3])]

"""Skirts: straight, A-line, pencil, circle and half-circle, asymmetric hems, tiers, godets (cm).

A skirt is two halves, front and back, each drawn from outside with its hem at the bottom, its waist at the top;
its edges are named ``hem``, ``left`` (``+x``: the wearer's left on the front, right on the back), ``waist`` and
``right``. :func:`add_skirt` adds one to a :class:`~diffgi.garment.designs.outline.Garment` and returns the edges
its waist is sewn by (front, then back), each running from ``+x`` to ``-x``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.designs.outline import Garment, Outline, arc, polar
from diffgi.garment.pattern import Edge
from diffgi.garment.templates import Body

KINDS = ("straight", "a_line", "pencil", "circle", "half_circle", "asymmetric", "tiered", "godet")
# a full circle's two half rings start with the waist sagging between straight sides at the top of the
# arrangement's cylinder, and fall off the body: it is built but not sampled until the arrangement wraps a
# ring sector into a cone
SAMPLED = tuple(k for k in KINDS if k != "circle")
FLARES = {"straight": (1.0, 1.1), "a_line": (1.2, 1.8), "pencil": (0.88, 0.97), "asymmetric": (1.1, 1.6),
          "tiered": (1.0, 1.15), "godet": (0.95, 1.1)}


@dataclass(frozen=True)
class SkirtDesign:
    """What shapes a skirt.

    Attributes:
        kind: one of :data:`KINDS`.
        length: waist to hem at its longest (cm).
        flare: hem over hip circumference (straight, A-line, pencil, asymmetric, the first tier, godet skirts).
        ease: added to the hip circumference (cm).
        slant: asymmetric hems: how much shorter one side is, as a share of the length.
        tiers: tiered skirts: 2 or 3.
        gather: tiered skirts: each tier's top over the hem of the tier above.
        godet: godet skirts: the share of the length the godets reach up; ``godet_width`` their hem (cm).
    """

    kind: str = "a_line"
    length: float = 55.0
    flare: float = 1.4
    ease: float = 8.0
    slant: float = 0.0
    tiers: int = 2
    gather: float = 1.4
    godet: float = 0.4
    godet_width: float = 24.0

    @classmethod
    def sample(cls, rng: np.random.Generator, kind: str | None = None, length: tuple[float, float] = (40.0, 80.0)
               ) -> SkirtDesign:
        """A random skirt of ``kind`` (or any), ``length`` cm in the given range."""
        kind = kind or SAMPLED[int(rng.integers(len(SAMPLED)))]
        lo, hi = FLARES.get(kind, (1.0, 1.0))
        return cls(kind=kind, length=float(rng.uniform(*length)), flare=float(rng.uniform(lo, hi)),
                   ease=float(rng.uniform(4.0, 12.0)), slant=float(rng.uniform(0.15, 0.35)),
                   tiers=int(rng.integers(2, 4)), gather=float(rng.uniform(1.05, 1.2)),
                   godet=float(rng.uniform(0.3, 0.5)), godet_width=float(rng.uniform(16.0, 32.0)))


def _waist_half(body: Body) -> float:
    return (body.waist + 4.0) / 4


def _gore(g: Garment, name: str, body: Body, s: SkirtDesign, top_half: float, length: float, hem_half: float,
          hem_drop: tuple[float, float] = (0.0, 0.0), hip_curve: bool = True) -> Outline:
    """A trapezoid half-skirt: ``top_half`` wide at the waist, ``hem_half`` at the hem, the hem's corners raised by
    ``hem_drop = (-x corner, +x corner)``; the sides curve out over the hip."""
    o = Outline(name)
    hip = (body.hip + s.ease) / 4
    hip_y = length - (body.waist_height - body.hip_height)

    def side(sign: float, drop: float) -> Edge:
        """The side from the hem corner (raised ``drop``) to the waist: out over the hip where the hip lies on it,
        else a slight curve."""
        if hip_curve and drop + 2.0 < hip_y < length - 2.0:
            x = hip + 0.6 * (hem_half - hip) * ((hip_y - drop) / (length - drop))
            return Edge("quadratic", ((sign * max(x, top_half), hip_y),))
        return Edge("quadratic", ((sign * (0.5 * (top_half + hem_half) + 0.5), 0.5 * (drop + length)),))

    o.add((-hem_half, hem_drop[0]), "hem", Edge("quadratic", ((0.0, min(hem_drop) - 2.0),)))
    o.add((hem_half, hem_drop[1]), "left", side(1.0, hem_drop[1]))
    o.add((top_half, length), "waist", Edge("quadratic", ((0.0, length + 1.0),)))
    o.add((-top_half, length), "right", side(-1.0, hem_drop[0]))
    return g.add(o)


def _sides(g: Garment, front: str, back: str, ra: tuple[float, float] = (0.0, 1.0),
           rb: tuple[float, float] = (0.0, 1.0)) -> None:
    """Sew a front and a back half at both sides (front's left to back's right, and the other way), over the
    ranges ``ra`` of the front's sides and ``rb`` of the back's (from the hem on the front's left)."""
    g.sew((front, "left"), (back, "right"), range_a=ra, range_b=rb)
    g.sew((front, "right"), (back, "left"), range_a=(1.0 - ra[1], 1.0 - ra[0]), range_b=(1.0 - rb[1], 1.0 - rb[0]))


def _ring(g: Garment, name: str, waist_half_arc: float, length: float, span: float) -> Outline:
    """A ring sector (``span`` radians) whose inner arc, ``waist_half_arc`` long, is the waist."""
    r_in = waist_half_arc / span
    r_out = r_in + length
    c = (0.0, 0.0)
    a0, a1 = -np.pi / 2 - span / 2, -np.pi / 2 + span / 2
    o = Outline(name)
    o.add(polar(c, r_out, a0), "hem", arc(c, r_out, a0, a1, 16))
    o.add(polar(c, r_out, a1), "left")
    o.add(polar(c, r_in, a1), "waist", arc(c, r_in, a1, a0, 8))
    o.add(polar(c, r_in, a0), "right")
    return g.add(o)


def add_skirt(g: Garment, body: Body, s: SkirtDesign, prefix: str = "") -> list[tuple[str, str]]:
    """Add the skirt ``s`` (panels ``{prefix}front``, ``{prefix}back``, ...) to ``g``; returns its waist edges."""
    if s.kind not in KINDS:
        raise ValueError(f"unknown skirt kind {s.kind!r}; choose one of {', '.join(KINDS)}")
    f, b = f"{prefix}front", f"{prefix}back"
    extra = prefix or "skirt_"  # tiers and godets are named as skirt pieces
    w = _waist_half(body)
    hip = (body.hip + s.ease) / 4
    if s.kind in ("straight", "a_line", "pencil"):
        _gore(g, f, body, s, w, s.length, hip * s.flare)
        _gore(g, b, body, s, w, s.length, hip * s.flare)
        _sides(g, f, b)
    elif s.kind == "asymmetric":
        up = s.slant * s.length  # the wearer's right side is this much shorter
        _gore(g, f, body, s, w, s.length, hip * s.flare, hem_drop=(up, 0.0))
        _gore(g, b, body, s, w, s.length, hip * s.flare, hem_drop=(0.0, up))
        _sides(g, f, b)
    elif s.kind in ("circle", "half_circle"):
        span = np.pi if s.kind == "circle" else np.pi / 2
        arc_len = (body.waist + 4.0) / 2
        _ring(g, f, arc_len, s.length, span)
        _ring(g, b, arc_len, s.length, span)
        _sides(g, f, b)
    elif s.kind == "tiered":
        n = max(2, min(3, s.tiers))
        lengths = np.full(n, s.length / n)
        top, above = w, (f, b)
        for k in range(n):
            hem = max(hip * s.flare, top) if k == 0 else top * 1.05
            tf, tb = (f, b) if k == 0 else (f"{extra}tier{k + 1}_front", f"{extra}tier{k + 1}_back")
            _gore(g, tf, body, s, top, float(lengths[k]), hem, hip_curve=k == 0)
            _gore(g, tb, body, s, top, float(lengths[k]), hem, hip_curve=k == 0)
            _sides(g, tf, tb)
            if k > 0:
                g.sew((above[0], "hem"), (tf, "waist"))
                g.sew((above[1], "hem"), (tb, "waist"))
            above = (tf, tb)
            top = hem * s.gather
    else:  # godet: the side seams open below, a triangle set into each opening
        _gore(g, f, body, s, w, s.length, hip * s.flare)
        _gore(g, b, body, s, w, s.length, hip * s.flare)
        _sides(g, f, b, ra=(s.godet, 1.0), rb=(0.0, 1.0 - s.godet))
        side = g.outlines[f].panel().edge_length(g.edge(f, "left"))
        reach = s.godet * side
        half = min(s.godet_width / 2, 0.8 * reach)
        height = float(np.sqrt(reach**2 - half**2))
        for where in ("left", "right"):
            name = f"{extra}godet_{where}"
            o = Outline(name)
            o.add((-half, 0.0), "hem", Edge("quadratic", ((0.0, -1.5),)))
            o.add((half, 0.0), "back_side")
            o.add((0.0, height), "front_side")
            g.add(o)
            # seen from outside at the wearer's left the back is to the right (+x): at the right, the front is
            fs, bs = ("left", "right") if where == "left" else ("right", "left")
            front_range = (0.0, s.godet) if fs == "left" else (1.0 - s.godet, 1.0)
            back_range = (1.0 - s.godet, 1.0) if bs == "right" else (0.0, s.godet)
            a, c = ((name, "front_side"), (name, "back_side")) if where == "left" else \
                ((name, "back_side"), (name, "front_side"))
            g.sew((f, fs), a, range_a=front_range)
            g.sew((b, bs), c, range_a=back_range)
    return [(f, "waist"), (b, "waist")]

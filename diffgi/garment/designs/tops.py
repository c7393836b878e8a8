"""Bodices, collars and sleeves (cm): necklines round, V, boat and square; cropped to long, loose or fitted, with
waist darts; a front opening or a centre-front seam; stand collars; sleeveless, cap, short to long, flared, with
cuffs.

A bodice panel is drawn from outside with its hem on ``y = 0``; a front's ``+x`` is the wearer's left, a back's the
wearer's right. Its edges are named ``hem``, ``side+``, ``arm+``, ``shoulder+``, ``neck``, ``shoulder-``, ``arm-``,
``side-`` (counter-clockwise from the hem's ``-x`` corner); a front split at the centre is ``left_front`` (the
``+x`` half, with a ``centre`` edge) and ``right_front``; darts add ``dart*`` edges to the hem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.designs.outline import Garment, Outline
from diffgi.garment.pattern import Edge, Panel
from diffgi.garment.templates import Body, Design, sleeve

NECKLINES = ("round", "v", "boat", "square")
SLEEVES = ("none", "cap", "short", "elbow", "long")
SLEEVE_LENGTHS = {"cap": (4.0, 9.0), "short": (12.0, 25.0), "elbow": (28.0, 38.0), "long": (45.0, 58.0)}
FRONTS = ("whole", "opening", "centre_seam")
# the front of a bodice that ends at the waist is this share of the bust longer than the shoulder-to-waist height:
# it goes over the bust (draped, a bodice cut to the height alone sits 7 cm above the natural waist)
BUST_PATH = 0.075


@dataclass(frozen=True)
class BodiceDesign:
    """What shapes a bodice.

    Attributes:
        length: neck point to hem (cm); ``None`` ends it at the natural waist (dresses, jumpsuits).
        ease: added to the bust (and hip) circumference (cm).
        fitted: the hem follows the waist (plus ease) instead of the hip.
        neckline: one of :data:`NECKLINES`; ``neck_width``, ``neck_depth`` its size (cm).
        front: one of :data:`FRONTS`.
        darts: waist darts in the front (a free hem only): their width at the hem (cm), 0 for none.
        armhole: depth of the armhole below the neck point (cm).
        drop: a waist-length bodice's extra length (cm): the sitting ease of a jumpsuit, whose trousers would
            otherwise be pulled up into the crotch.
    """

    length: float | None = 66.0
    ease: float = 10.0
    fitted: bool = False
    neckline: str = "round"
    neck_width: float = 18.0
    neck_depth: float = 9.0
    front: str = "whole"
    darts: float = 0.0
    armhole: float = 24.5
    drop: float = 0.0

    @classmethod
    def sample(cls, rng: np.random.Generator, to_waist: bool = False, drop: tuple[float, float] = (0.0, 0.0)
               ) -> BodiceDesign:
        """A random bodice; ``to_waist`` ends it at the natural waist (no darts: its hem is sewn), ``drop`` cm
        below it (a range)."""
        fitted = bool(rng.random() < 0.4)
        neckline = NECKLINES[int(rng.integers(len(NECKLINES)))]
        return cls(
            length=None if to_waist else float(rng.uniform(42.0, 80.0)),
            ease=float(rng.uniform(4.0, 10.0) if fitted else rng.uniform(8.0, 20.0)), fitted=fitted,
            neckline=neckline, neck_width=float(rng.uniform(24.0, 30.0) if neckline == "boat" else rng.uniform(16, 21)),
            neck_depth=float(rng.uniform(3.0, 6.0) if neckline == "boat" else rng.uniform(7.0, 16.0)),
            front=FRONTS[int(rng.choice(3, p=(0.6, 0.2, 0.2)))],
            darts=float(rng.uniform(2.0, 4.0)) if fitted and not to_waist and rng.random() < 0.6 else 0.0,
            armhole=float(rng.uniform(22.0, 27.0)), drop=float(rng.uniform(*drop)) if to_waist else 0.0,
        )


@dataclass(frozen=True)
class SleeveDesign:
    """What shapes the sleeves: ``kind`` (:data:`SLEEVES`), ``length`` below the cap (cuff included; at most to
    the wrist), ``cap_height``, the
    circumference at the cuff (``cuff_width``; ``flare`` lets it exceed the underarm's), a cuff band ``cuff`` cm
    high (0: none) (cm)."""

    kind: str = "short"
    length: float = 22.0
    cap_height: float = 8.0
    cuff_width: float = 32.0
    flare: bool = False
    cuff: float = 0.0

    @classmethod
    def sample(cls, rng: np.random.Generator, kind: str | None = None) -> SleeveDesign:
        kind = kind or SLEEVES[int(rng.choice(len(SLEEVES), p=(0.15, 0.1, 0.35, 0.15, 0.25)))]
        flare = bool(rng.random() < 0.2)
        long = kind == "long"  # a cuff at the elbow starts at the forearm and is stretched over the elbow
        return cls(kind=kind, length=float(rng.uniform(*SLEEVE_LENGTHS.get(kind, (0.0, 0.0)))),
                   cap_height=float(rng.uniform(6.0, 10.0)),
                   cuff_width=float(rng.uniform(40.0, 56.0) if flare else rng.uniform(24.0, 34.0)), flare=flare,
                   cuff=float(rng.uniform(4.0, 8.0)) if long and not flare and rng.random() < 0.5 else 0.0)


def _neck(kind: str, nw: float, top: float, depth: float) -> Edge:
    """The neck edge from ``(nw, top)`` to ``(-nw, top)``."""
    if kind == "v":
        return Edge("polyline", ((0.0, top - depth),))
    if kind == "square":
        return Edge("polyline", ((0.9 * nw, top - depth), (-0.9 * nw, top - depth)))
    return Edge("quadratic", ((0.0, top - 2.0 * depth),))  # round, boat


def _half_neck(kind: str, nw: float, top: float, depth: float, left: bool) -> Edge:
    """Half the neck edge: from ``(nw, top)`` to the centre (``left``), or from the centre to ``(-nw, top)``."""
    if kind == "v":
        return Edge()
    if kind == "square":
        return Edge("polyline", (((0.9 if left else -0.9) * nw, top - depth),))
    return Edge("quadratic", (((nw if left else -nw) / 2, top - depth),))  # the halves of the round curve


def bodice_length(body: Body, b: BodiceDesign) -> float:
    """Neck point to hem (cm)."""
    if b.length is not None:
        return b.length
    return body.shoulder_height - body.waist_height + BUST_PATH * body.bust + b.drop


def _outline(name: str, body: Body, b: BodiceDesign, front: bool, part: str = "whole") -> Outline:
    """A bodice front or back, whole or one half (``part``: ``whole``, ``left`` (``+x``) or ``right``)."""
    length = bodice_length(body, b)
    chest = (body.bust + b.ease) / 4
    to_waist = b.length is None
    fit = body.waist + 4.0 + (0.0 if to_waist else b.ease) if b.fitted or to_waist else body.hip + b.ease
    hem = fit / 4 if to_waist else max(fit / 4, 0.75 * chest)  # a waist seam: as long as the waist it meets
    sh, drop = body.shoulder_width / 2, 4.0
    nw = b.neck_width / 2
    depth = b.neck_depth if front else 2.0
    kind = b.neckline if front else ("boat" if b.neckline == "boat" else "round")
    top = length
    arm_y = max(length - b.armhole, 4.0)
    side_ctl = lambda s: Edge("quadratic", ((s * ((hem + chest) / 2 + 1.0), arm_y / 2),))  # noqa: E731
    arm = lambda s: Edge("quadratic", ((s * (chest - 2.5), length - drop - 3.0),))  # noqa: E731
    o = Outline(name)
    darts = b.darts if front and b.darts > 0 and not to_waist else 0.0
    if part in ("whole", "left"):
        xs = -hem if part == "whole" else 0.0
        _hem(o, xs, hem, darts, min(arm_y * 0.6, 14.0), part)
        o.add((hem, 0.0), "side+", side_ctl(1.0))
        o.add((chest, arm_y), "arm+", arm(1.0))
        o.add((sh, length - drop), "shoulder+")
        if part == "whole":
            o.add((nw, top), "neck", _neck(kind, nw, top, depth))
        else:
            o.add((nw, top), "neck", _half_neck(kind, nw, top, depth, left=True))
            o.add((0.0, top - depth), "centre")
            return o
    else:
        _hem(o, -hem, 0.0, darts, min(arm_y * 0.6, 14.0), part)
        o.add((0.0, 0.0), "centre")
        o.add((0.0, top - depth), "neck", _half_neck(kind, nw, top, depth, left=False))
    o.add((-nw, top), "shoulder-")
    o.add((-sh, length - drop), "arm-", arm(-1.0))
    o.add((-chest, arm_y), "side-", side_ctl(-1.0))
    return o


def _hem(o: Outline, x0: float, x1: float, dart: float, dart_len: float, part: str) -> None:
    """The hem from ``(x0, 0)`` towards ``(x1, 0)``, with a waist dart at each quarter of a whole front (one in a
    half), ``dart`` cm wide."""
    if dart <= 0:
        o.add((x0, 0.0), "hem")
        return
    centres = {"whole": (-0.5 * x1, 0.5 * x1), "left": (0.5 * x1,), "right": (0.5 * x0,)}[part]
    o.add((x0, 0.0), "hem")
    for k, c in enumerate(centres):
        o.add((c - dart / 2, 0.0), f"dart{k}_in")
        o.add((c, dart_len), f"dart{k}_out")
        o.add((c + dart / 2, 0.0), f"hem{k + 1}")


def add_bodice(g: Garment, body: Body, b: BodiceDesign, prefix: str = "") -> dict[str, list[tuple[str, str]]]:
    """Add a bodice (front, whole or in halves, and back) to ``g``, sewn at the sides, shoulders (and centre).

    Returns ``{"hem": [...], "neck_front": [...], "neck_back": [...], "arm+": [...], "arm-": [...]}``: the
    ``(panel, edge)`` of each free edge, fronts first (a split front: its left half first).
    """
    back = f"{prefix}back"
    split = b.front in ("opening", "centre_seam")
    fronts = [f"{prefix}left_front", f"{prefix}right_front"] if split else [f"{prefix}front"]
    for name, part in zip(fronts, ("left", "right") if split else ("whole",), strict=True):
        g.add(_outline(name, body, b, True, part))
    g.add(_outline(back, body, b, False))
    fl, fr = fronts[0], fronts[-1]
    g.sew((fl, "side+"), (back, "side-"))
    g.sew((fr, "side-"), (back, "side+"))
    g.sew((fl, "shoulder+"), (back, "shoulder-"))
    g.sew((fr, "shoulder-"), (back, "shoulder+"))
    if b.front == "centre_seam":
        g.sew((fl, "centre"), (fr, "centre"))
    for name in fronts:
        o = g.outlines[name]
        for k in range(2):
            if f"dart{k}_in" in o.names:
                g.sew((name, f"dart{k}_in"), (name, f"dart{k}_out"))
    hems = [(f, e) for f in fronts for e in g.outlines[f].names if e.startswith("hem")]
    return {"hem": hems + [(back, "hem")], "neck_front": [(f, "neck") for f in fronts],
            "neck_back": [(back, "neck")], "arm+": [(fl, "arm+"), (back, "arm-")],
            "arm-": [(fr, "arm-"), (back, "arm+")]}


def add_sleeves(g: Garment, body: Body, s: SleeveDesign, edges: dict[str, list[tuple[str, str]]]) -> None:
    """Sew a pair of sleeves (two halves each) into the armholes ``edges["arm+"]`` (the wearer's left: front,
    back) and ``edges["arm-"]``; with a cuff band when ``s.cuff`` > 0."""
    if s.kind == "none":
        return
    # a sleeve (with its cuff) ends at the wrist at the longest: the hand is wider than any cuff
    length = min(s.length, body.arm_length - s.cap_height - 2.0) - s.cuff
    d = Design(sleeve_length=max(length, 2.0), cap_height=s.cap_height, cuff_width=s.cuff_width)
    flare = 1.6 if s.flare else 0.95
    for side, key, f_rev, b_rev in (("left", "arm+", False, True), ("right", "arm-", True, False)):
        (front, f_edge), (back, b_edge) = edges[key]
        sf = sleeve(body, d, side, True, g.outlines[front].panel().edge_length(g.edge(front, f_edge)), flare)
        sb = sleeve(body, d, side, False, g.outlines[back].panel().edge_length(g.edge(back, b_edge)), flare)
        for panel in (sf, sb):
            g.add(_named(panel, ("fold", "cuff", "underarm", "cap")))
        g.sew((sf.name, "fold"), (sb.name, "fold"), reverse=False)
        g.sew((sf.name, "underarm"), (sb.name, "underarm"), reverse=False)
        g.sew((sf.name, "cap"), (front, f_edge), reverse=f_rev)
        g.sew((sb.name, "cap"), (back, b_edge), reverse=b_rev)
        if s.cuff > 0:
            add_band(g, f"{side}_cuff", [(sf.name, "cuff"), (sb.name, "cuff")], s.cuff)


def _named(panel: Panel, names: tuple[str, ...]) -> Outline:
    """An :class:`Outline` of an existing panel, its edges named in order."""
    return Outline(panel.name, list(panel.vertices), list(names), list(panel.edges))


@dataclass(frozen=True)
class CollarDesign:
    """A stand collar ``height`` cm high, sewn round the neckline (open at the centre front of an open front)."""

    height: float = 5.0

    @classmethod
    def sample(cls, rng: np.random.Generator) -> CollarDesign:
        return cls(height=float(rng.uniform(3.0, 7.0)))


def add_collar(g: Garment, c: CollarDesign, edges: dict[str, list[tuple[str, str]]], open_front: bool) -> None:
    """Sew a stand collar round the neckline ``edges["neck_front"]`` + ``edges["neck_back"]``: a band closed at
    the shoulder for a whole front, open at the centre front for a split one."""
    fronts, back = edges["neck_front"], edges["neck_back"]
    if len(fronts) == 1:
        add_band(g, "collar", fronts + back, c.height, sewn="bottom")
        return
    # from the centre front round the wearer's right, the back, the left, to the centre front again
    add_band(g, "collar", [fronts[1], *back, fronts[0]], c.height, sewn="bottom", closed=not open_front)


def _joined_corners(g: Garment) -> dict[tuple[str, int], set[tuple[str, int]]]:
    """Which panel corners the seams of ``g`` sew together (``(panel, corner index)``; the ends of whole edges)."""
    out: dict[tuple[str, int], set[tuple[str, int]]] = {}

    def ends(panel: str, edge: int, rng: tuple[float, float]) -> dict[float, tuple[str, int]]:
        n = len(g.outlines[panel].corners)
        return {t: (panel, (edge + int(t)) % n) for t in (0.0, 1.0) if t in rng}

    for sm in g.seams:
        a, b = ends(sm.panel_a, sm.edge_a, sm.range_a), ends(sm.panel_b, sm.edge_b, sm.range_b)
        for ta, ca in a.items():
            u = (ta - sm.range_a[0]) / (sm.range_a[1] - sm.range_a[0])
            tb = sm.range_b[0] + ((1.0 - u) if sm.reverse else u) * (sm.range_b[1] - sm.range_b[0])
            if tb in b:
                out.setdefault(ca, set()).add(b[tb])
                out.setdefault(b[tb], set()).add(ca)
    return out


def ring_directions(g: Garment, edges: list[tuple[str, str]]) -> list[bool]:
    """The ``reverse`` flag each of ``edges`` is sewn to a band with, so that the band runs round them as one ring
    (each edge's first sewn corner is sewn to the last of the edge before it), not twisted between them."""
    joined = _joined_corners(g)

    def corners(i: int) -> tuple[tuple[str, int], tuple[str, int]]:
        """Edge ``i``'s first and last corner."""
        p, e = edges[i]
        k, n = g.edge(p, e), len(g.outlines[p].corners)
        return (p, k), (p, (k + 1) % n)

    def near(c: tuple[str, int]) -> set[tuple[str, int]]:
        return joined.get(c, set()) | {c}

    flags: list[bool] = []
    last: tuple[str, int] | None = None
    for i in range(len(edges)):
        first, second = corners(i)  # with reverse the band meets ``second`` first
        if last is None:  # the first edge: the way whose last corner meets the next edge (a ring's first, any)
            nxt = set(corners(i + 1)) if len(edges) > 1 else set()
            reverse = not (near(second) & nxt) or bool(near(first) & nxt)
        else:
            reverse = second in near(last) or first not in near(last)
        flags.append(reverse)
        last = first if reverse else second
    return flags


def add_band(g: Garment, name: str, edges: list[tuple[str, str]], height: float, sewn: str = "top",
             closed: bool = True) -> None:
    """A band ``height`` cm high sewn round ``edges``: one rectangle whose ``sewn`` edge (``"top"`` for a cuff
    hanging below a sleeve, ``"bottom"`` for a waistband or a collar standing above its edge) takes each edge in
    turn, its two ends sewn together (unless not ``closed``: an open collar)."""
    lengths = [g.outlines[p].panel().edge_length(g.edge(p, e)) for p, e in edges]
    total = float(sum(lengths))
    o = Outline(name)
    o.add((0.0, 0.0), "bottom")
    o.add((total, 0.0), "end+")
    o.add((total, height), "top")
    o.add((0.0, height), "end-")
    g.add(o)
    at = 0.0
    for (p, e), n, reverse in zip(edges, lengths, ring_directions(g, edges), strict=True):
        g.sew((name, sewn), (p, e), reverse=reverse, range_a=(at / total, (at + n) / total))
        at += n
    if closed:
        g.sew((name, "end+"), (name, "end-"))

"""Parametric garment templates from body measurements: tee, shirt, dress, A-line skirt, trousers.

All lengths are centimetres. Panels are drawn as seen from outside the
garment (right side of the fabric towards the viewer), so a front panel's
``+x`` edge is the wearer's left and a back panel's ``+x`` edge the wearer's
right. Placements put the panels around a mannequin standing on ``y = 0``
facing ``+z`` (see :mod:`diffgi.garment.body`): fronts at ``+z``, backs
turned half a turn about ``y`` at ``-z``, sleeves along arms held ``arm_angle``
degrees out from the body.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from diffgi.garment.pattern import Edge, Panel, Pattern, Seam

FAMILIES = ("tee", "shirt", "dress", "skirt", "trousers")
# upper-body panels start this far above their final place, so that shoulder
# seams close above the shoulders and the garment then settles onto them
LIFT_CM = 8.0
SLEEVE_LIFT_CM = 5.0  # likewise, sleeves start this far above their arm


@dataclass(frozen=True)
class Body:
    """Body measurements (cm) and the arm pose (degrees from vertical)."""

    height: float = 170.0
    bust: float = 92.0
    waist: float = 76.0
    hip: float = 98.0
    shoulder_width: float = 40.0
    arm_length: float = 58.0
    inseam: float = 78.0
    arm_angle: float = 45.0

    # proportions of GarmentCode's average body (diffgi.garment.body.landmarks on resources/body/mean_all.npz;
    # tests/diffgi/garment/body/test_scan.py checks them)
    SHOULDER_RATIO = 0.827  # shoulder points over height
    WAIST_RATIO = 0.648  # natural waist over height
    HIP_RATIO = 0.197  # fullest hip: this far from the crotch to the waist

    @property
    def shoulder_height(self) -> float:
        """Height of the shoulder points above the floor."""
        return self.SHOULDER_RATIO * self.height

    @property
    def waist_height(self) -> float:
        """Height of the natural waist."""
        return self.WAIST_RATIO * self.height

    @property
    def hip_height(self) -> float:
        """Height of the fullest hip."""
        return self.inseam + self.HIP_RATIO * (self.waist_height - self.inseam)

    def depth(self, circumference: float) -> float:
        """Half the front-to-back depth of an ellipse-like section of this circumference (cm)."""
        return circumference / (2 * np.pi) * 0.85


@dataclass(frozen=True)
class Design:
    """Design parameters (cm) shared by the templates; each template reads the ones it needs."""

    body_length: float = 66.0  # shoulder to hem (tee, shirt); shoulder to hem for a dress is dress_length
    dress_length: float = 100.0
    skirt_length: float = 55.0
    sleeve_length: float = 22.0
    sleeve_width: float = 36.0  # sets the armhole depth (0.68x); the sleeve fits the armhole
    cuff_width: float = 32.0
    cap_height: float = 8.0
    neck_width: float = 18.0
    neck_depth: float = 9.0
    ease: float = 10.0  # added to the bust/hip circumference
    flare: float = 1.4  # hem circumference over hip circumference (skirt, dress)
    trouser_hem: float = 42.0  # circumference at the ankle


def _panel(name: str, pts: list, curves: dict[int, Edge], translation, rotation) -> Panel:
    edges = tuple(curves.get(k, Edge()) for k in range(len(pts)))
    return Panel(name, tuple((float(x), float(y)) for x, y in pts), edges,
                 translation=tuple(float(v) for v in translation), rotation=tuple(float(v) for v in rotation))


def _bodice(body: Body, d: Design, length: float, hem_half: float, front: bool, name: str) -> Panel:
    """Front or back bodice (with its hem at ``y = 0``); 8 edges, see the module docstring."""
    chest = (body.bust + d.ease) / 4
    sh = body.shoulder_width / 2
    armhole = 0.68 * d.sleeve_width  # armhole depth below the top of the panel (below the armpit)
    drop = 4.0
    nw = d.neck_width / 2
    neck = d.neck_depth if front else 2.0
    pts = [(-hem_half, 0), (hem_half, 0), (chest, length - armhole), (sh, length - drop),
           (nw, length), (-nw, length), (-sh, length - drop), (-chest, length - armhole)]
    curves = {
        1: Edge("quadratic", (((hem_half + chest) / 2 + 1.0, (length - armhole) / 2),)),
        2: Edge("quadratic", ((chest - 2.5, length - drop - 3.0),)),
        4: Edge("quadratic", ((0.0, length - 2 * neck),)),
        6: Edge("quadratic", ((-chest + 2.5, length - drop - 3.0),)),
        7: Edge("quadratic", ((-(hem_half + chest) / 2 - 1.0, (length - armhole) / 2),)),
    }
    z = body.depth(body.bust) + 3.0
    y0 = body.shoulder_height - length + LIFT_CM
    if front:
        return _panel(name, pts, curves, (0.0, y0, z), (0.0, 0.0, 0.0))
    return _panel(name, pts, curves, (0.0, y0, -z), (0.0, 180.0, 0.0))


def _euler(x_axis: np.ndarray, y_axis: np.ndarray) -> tuple[float, float, float]:
    """XYZ Euler angles (degrees) of the rotation taking the panel's x and y axes to these."""
    from scipy.spatial.transform import Rotation

    x = x_axis / np.linalg.norm(x_axis)
    y = y_axis / np.linalg.norm(y_axis)
    return tuple(float(a) for a in Rotation.from_matrix(np.stack([x, y, np.cross(x, y)], axis=1)).as_euler(
        "xyz", degrees=True))  # type: ignore[return-value]


def sleeve(body: Body, d: Design, side: str, front: bool, armhole_cm: float, max_flare: float = 0.95) -> Panel:
    """Half a sleeve laid along the arm: from the shoulder (x = 0) to the cuff, top fold on y = 0.

    Edges: 0 top fold, 1 cuff, 2 underarm, 3 cap. The outline is mirrored
    (underarm at ``+y``) where that keeps the top fold uppermost on the arm.
    The half-width at the underarm is chosen so the cap is as long as the
    armhole it is sewn to (``armhole_cm``); the cuff is at most ``max_flare`` times that width (a flared sleeve
    is wider at the cuff than at the underarm).
    """
    ls, cw = d.sleeve_length + d.cap_height, d.cuff_width / 2
    mirror = (side == "left") != front
    m = 1.0 if mirror else -1.0

    def cap(bw: float) -> Edge:
        return Edge("quadratic", ((d.cap_height * 0.2, m * bw * 0.8),))

    lo, hi = 1.0, 3.0 * armhole_cm
    for _ in range(40):  # bisection on the cap length
        bw = 0.5 * (lo + hi)
        trial = Panel("cap", ((d.cap_height, m * bw), (0.0, 0.0), (ls, 0.0)), (cap(bw), Edge(), Edge()))
        lo, hi = (bw, hi) if trial.edge_length(0) < armhole_cm else (lo, bw)
    cw = min(cw, max_flare * bw)
    pts = [(0.0, 0.0), (ls, 0.0), (ls, m * cw), (d.cap_height, m * bw)]
    curves = {3: cap(bw)}
    a = np.radians(body.arm_angle)
    sign = 1.0 if side == "left" else -1.0
    down_arm = np.array([sign * np.sin(a), -np.cos(a), 0.0])
    normal = np.array([0.0, 0.0, 1.0 if front else -1.0])
    y_axis = np.cross(normal, down_arm)
    shoulder = np.array([sign * body.shoulder_width / 2, body.shoulder_height - 2.0 + LIFT_CM, 0.0])
    z = body.depth(0.3 * body.bust) + 3.0
    name = f"{side}_sleeve_{'f' if front else 'b'}"
    # start above the arm (across it, upwards) so that the top fold closes over the arm, not through it
    over_arm = np.array([sign * np.cos(a), np.sin(a), 0.0]) * SLEEVE_LIFT_CM
    return _panel(name, pts, curves, shoulder + normal * z + over_arm, _euler(down_arm, y_axis))


def tee(body: Body = Body(), design: Design = Design(), shirt: bool = False) -> Pattern:
    """A tee (or, with ``shirt``, a longer shirt with a deeper neck) with half-sleeves."""
    d = replace(design, body_length=design.body_length + (10.0 if shirt else 0.0),
                neck_depth=design.neck_depth + (3.0 if shirt else 0.0))
    hem = (body.hip + d.ease) / 4
    front = _bodice(body, d, d.body_length, hem, True, "front")
    back = _bodice(body, d, d.body_length, hem, False, "back")
    panels = [front, back]
    seams = [Seam("front", 1, "back", 7), Seam("front", 7, "back", 1),  # sides
             Seam("front", 3, "back", 5), Seam("front", 5, "back", 3)]  # shoulders
    # cap to armhole: the reverse flags follow the edges' directions in 3D (see module notes)
    for side, f_arm, b_arm, f_rev, b_rev in (("left", 2, 6, False, True), ("right", 6, 2, True, False)):
        sf = sleeve(body, d, side, True, front.edge_length(f_arm))
        sb = sleeve(body, d, side, False, back.edge_length(b_arm))
        panels += [sf, sb]
        seams += [
            Seam(sf.name, 0, sb.name, 0, reverse=False),  # top fold line
            Seam(sf.name, 2, sb.name, 2, reverse=False),  # underarm
            Seam(sf.name, 3, "front", f_arm, reverse=f_rev),
            Seam(sb.name, 3, "back", b_arm, reverse=b_rev),
        ]
    return Pattern("shirt" if shirt else "tee", tuple(panels), tuple(seams)).counter_clockwise()


def _skirt_panels(body: Body, d: Design, length: float, waist_y: float, prefix: str = "") -> list[Panel]:
    w = (body.waist + 4.0) / 4
    h = (body.hip + d.ease) / 4
    hem = h * d.flare
    hip_y = length - (body.waist_height - body.hip_height)
    pts = [(-hem, 0.0), (hem, 0.0), (w, length), (-w, length)]
    curves = {
        0: Edge("quadratic", ((0.0, -2.0),)),
        1: Edge("quadratic", ((h + 0.6 * (hem - h) * (hip_y / length), hip_y),)),
        2: Edge("quadratic", ((0.0, length + 1.0),)),
        3: Edge("quadratic", ((-(h + 0.6 * (hem - h) * (hip_y / length)), hip_y),)),
    }
    z = body.depth(body.hip) + 3.0
    y0 = waist_y - length
    return [
        _panel(f"{prefix}front", pts, curves, (0.0, y0, z), (0.0, 0.0, 0.0)),
        _panel(f"{prefix}back", pts, curves, (0.0, y0, -z), (0.0, 180.0, 0.0)),
    ]


def skirt(body: Body = Body(), design: Design = Design()) -> Pattern:
    """An A-line skirt of two panels hanging from the waist."""
    panels = _skirt_panels(body, design, design.skirt_length, body.waist_height)
    seams = (Seam("front", 1, "back", 3), Seam("front", 3, "back", 1))
    return Pattern("skirt", tuple(panels), seams).counter_clockwise()


def dress(body: Body = Body(), design: Design = Design()) -> Pattern:
    """A sleeveless dress: a bodice joined at the waist to an A-line skirt."""
    bodice_len = body.shoulder_height - body.waist_height
    waist_half = (body.waist + 4.0) / 4
    front = _bodice(body, design, bodice_len, waist_half, True, "bodice_front")
    back = _bodice(body, design, bodice_len, waist_half, False, "bodice_back")
    # straight sides on a bodice that ends at the waist
    front = replace(front, edges=front.edges[:1] + (Edge(),) + front.edges[2:7] + (Edge(),))
    back = replace(back, edges=back.edges[:1] + (Edge(),) + back.edges[2:7] + (Edge(),))
    skirt_len = design.dress_length - bodice_len
    sk = _skirt_panels(body, design, skirt_len, body.waist_height, prefix="skirt_")
    seams = (
        Seam("bodice_front", 1, "bodice_back", 7), Seam("bodice_front", 7, "bodice_back", 1),
        Seam("bodice_front", 3, "bodice_back", 5), Seam("bodice_front", 5, "bodice_back", 3),
        Seam("skirt_front", 1, "skirt_back", 3), Seam("skirt_front", 3, "skirt_back", 1),
        Seam("bodice_front", 0, "skirt_front", 2), Seam("bodice_back", 0, "skirt_back", 2),
    )
    return Pattern("dress", (front, back, *sk), seams).counter_clockwise()


def trousers(body: Body = Body(), design: Design = Design()) -> Pattern:
    """Trousers of four panels (left/right x front/back) hanging from the waist.

    A left front leg, seen from the front: centre front at ``x = 0``, the
    side seam towards ``+x``, the crotch curve out to ``-x``. Edges: 0 hem,
    1 outseam, 2 waist, 3 crotch curve, 4 inseam. The other legs are mirror
    images, so after making every outline counter-clockwise their edge
    numbers differ; seams are given before that, where all four panels share
    this numbering and sewn edges run the same way in 3D.
    """
    rise = body.waist_height - body.inseam
    length = body.waist_height - 3.0
    w, h, hem = (body.waist + 4.0) / 4, (body.hip + design.ease) / 4, design.trouser_hem / 2
    c = 0.3 * h
    centre = (h - c) / 2 - c / 2
    base = [(centre - hem / 2, 0.0), (centre + hem / 2, 0.0), (w, length), (0.0, length), (-c, length - rise)]
    curves = {1: Edge("quadratic", ((h - c / 2, length - rise),)),
              3: Edge("quadratic", ((0.0, length - rise),))}
    z = body.depth(body.hip) + 3.0
    panels = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        for part, front in (("f", True), ("b", False)):
            flip = sign if front else -sign  # 2D x maps to world x (fronts) or -x (backs, turned about y)
            pts = [(flip * x, y) for x, y in base]
            crv = {k: Edge(e.kind, tuple((flip * x, y) for x, y in e.controls)) for k, e in curves.items()}
            # legs side by side: each crotch point on the centre line, so the panels do not overlap
            panels.append(_panel(f"{side}_{part}", pts, crv,
                                 (sign * c, body.waist_height - length, z if front else -z),
                                 (0.0, 0.0 if front else 180.0, 0.0)))
    seams = (
        Seam("left_f", 1, "left_b", 1, reverse=False), Seam("left_f", 4, "left_b", 4, reverse=False),
        Seam("right_f", 1, "right_b", 1, reverse=False), Seam("right_f", 4, "right_b", 4, reverse=False),
        Seam("left_f", 3, "right_f", 3, reverse=False), Seam("left_b", 3, "right_b", 3, reverse=False),
    )
    return Pattern("trousers", tuple(panels), seams).counter_clockwise()


TEMPLATES = {"tee": tee, "shirt": lambda b=Body(), d=Design(): tee(b, d, shirt=True), "dress": dress,
             "skirt": skirt, "trousers": trousers}


def make(family: str, body: Body = Body(), design: Design = Design()) -> Pattern:
    """The pattern of a template family.

    Raises:
        ValueError: an unknown family.
    """
    if family not in TEMPLATES:
        raise ValueError(f"unknown template {family!r}; choose one of {', '.join(FAMILIES)}")
    return TEMPLATES[family](body, design)


def sample_body(rng: np.random.Generator) -> Body:
    """A body around the default's measurements (each within +-8%), arms 35-55 degrees out."""
    b0 = Body()
    return Body(**{f.name: getattr(b0, f.name) * (1 + rng.uniform(-0.08, 0.08)) for f in fields(Body)
                   if f.name != "arm_angle"}, arm_angle=float(rng.uniform(35, 55)))


def sample(family: str | None = None, seed: int = 0) -> tuple[str, Body, Design, Pattern]:
    """A random, valid garment: a family (or the given one), a body and a design, seeded.

    Bodies vary around the defaults by about +-8%; designs over the ranges a
    pattern maker would use for each parameter.
    """
    rng = np.random.default_rng(seed)
    fam = family or FAMILIES[int(rng.integers(len(FAMILIES)))]
    body = sample_body(rng)
    design = Design(
        body_length=rng.uniform(58, 75), dress_length=rng.uniform(85, 120), skirt_length=rng.uniform(40, 75),
        sleeve_length=rng.uniform(12, 35), sleeve_width=rng.uniform(32, 42), cuff_width=rng.uniform(26, 36),
        cap_height=rng.uniform(6, 10), neck_width=rng.uniform(16, 21), neck_depth=rng.uniform(6, 13),
        ease=rng.uniform(6, 16), flare=rng.uniform(1.1, 1.9), trouser_hem=rng.uniform(36, 52),
    )
    pattern = make(fam, body, design)
    return fam, body, design, pattern

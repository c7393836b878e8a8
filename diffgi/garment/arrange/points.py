"""Arrangement points: named places on the body where a panel starts a drape, computed from the body itself.

Each point is a position a little off the body (the clearance), the outward direction there (the placed panel's
``+z``), the direction the panel's "up" is turned to, and the cylinder the panel is wrapped on: its axis (through
``centre`` along ``axis``) and radius, enclosing that body part's section plus the clearance. As in CLO, placing a
panel puts it at the point, facing out, bent on that cylinder (:mod:`.place`).

Units are centimetres (the pattern's), in the body's frame: ``y`` up, facing ``+z``, the wearer's left at ``+x``.

Points: ``{front,back}_{chest,waist,hip}`` (torso), ``{left,right}_shoulder``,
``{left,right}_{upper_arm,forearm}_{front,back}``, ``{left,right}_{thigh,shin}_{front,back}``, ``neck_front``,
``neck_back``, ``head_back``, ``head_left``, ``head_right`` (hoods: one piece, or its halves), ``waist`` (bands, the
front of the waist).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.body.landmarks import LEFT_ARM, LEFT_LEG, RIGHT_ARM, RIGHT_LEG, Landmarks, Measurer
from diffgi.garment.body.scan import SegmentedBody

CLEARANCE_CM = 3.0


@dataclass(frozen=True)
class ArrangementPoint:
    """A named place on the body (cm).

    Attributes:
        name: e.g. ``"front_chest"``.
        position: ``(3,)`` the point, ``clearance`` off the body.
        normal: ``(3,)`` unit, outward.
        up: ``(3,)`` unit, perpendicular to ``normal``: where a placed panel's up goes (the torso: ``+y``; a sleeve:
            towards the shoulder).
        centre: ``(3,)`` a point of the wrap cylinder's axis.
        axis: ``(3,)`` unit, the cylinder's axis (parallel to ``up``).
        radius: the cylinder's radius (the body part's section plus the clearance).
        label: words for a list in the app ("Front chest").
    """

    name: str
    position: np.ndarray
    normal: np.ndarray
    up: np.ndarray
    centre: np.ndarray
    axis: np.ndarray
    radius: float
    label: str


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


class _Builder:
    def __init__(self, body: SegmentedBody, clearance: float) -> None:
        self.m = Measurer(body.verts_v3, body.faces_f3, body.part_v)
        self.marks: Landmarks = self.m.landmarks()
        self.v = body.verts_v3 * 100.0
        self.part = body.part_v
        self.clear = clearance
        self.out: dict[str, ArrangementPoint] = {}

    def add(self, name: str, label: str, centre, axis, normal, radius: float) -> None:
        centre, axis = np.asarray(centre, dtype=np.float64), _unit(axis)
        normal = _unit(np.asarray(normal, dtype=np.float64) - (np.dot(normal, axis)) * axis)
        self.out[name] = ArrangementPoint(name, centre + radius * normal, normal, axis, centre, axis, float(radius),
                                          label)

    def ring(self, y_m: float, around: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Centre (cm) and enclosing radius (cm, clearance added) of the torso's section at ``y_m`` metres."""
        lp = self.m.torso(y_m)
        if lp is None:
            raise ValueError(f"the body has no torso section at y = {y_m:.2f} m")
        pts = lp.points_n3 * 100
        c = np.array([0.0, y_m * 100, float(pts[:, 2].mean())])
        r = float(np.linalg.norm((pts - c)[:, [0, 2]], axis=1).max())
        return c, r + self.clear

    def limb(self, part: int, start: np.ndarray, end: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Axis point, axis direction (towards ``start``) and enclosing radius (cm) of a limb's section at fraction
        ``f`` of the way from ``start`` to ``end`` (cm)."""
        axis = _unit(end - start)
        c = start + f * np.linalg.norm(end - start) * axis
        loops = [lp for lp in self.m.slicer.loops(axis, float(c @ axis) / 100.0)
                 if np.linalg.norm(lp.centroid * 100 - c) < 10.0]
        if not loops:
            raise ValueError(f"the body's limb has no section {100 * f:.0f}% of the way along")
        lp = min(loops, key=lambda lp: np.linalg.norm(lp.centroid * 100 - c))
        centre = lp.centroid * 100
        pts = lp.points_n3 * 100
        return centre, -axis, float(np.linalg.norm(pts - centre, axis=1).max()) + self.clear

    def leg_ends(self, part: int) -> tuple[np.ndarray, np.ndarray]:
        """Hip joint and ankle (cm) of a leg: centres of its vertices just below the crotch and above the foot."""
        v = self.v[self.part == part]
        crotch = self.marks.crotch_y * 100

        def centre_at(y: float) -> np.ndarray:
            band = v[np.abs(v[:, 1] - y) < 1.5]
            return np.array([band[:, 0].mean(), y, band[:, 2].mean()])

        return centre_at(crotch - 5.0), centre_at(0.12 * crotch)


def arrangement_points(body: SegmentedBody, clearance: float = CLEARANCE_CM) -> dict[str, ArrangementPoint]:
    """The arrangement points of a segmented body (see the module docstring), by name.

    Args:
        body: e.g. :func:`diffgi.garment.body.deformed_body`.
        clearance: cm between the body and the points (and the wrap cylinders).

    Raises:
        ValueError: a body whose parts cannot be measured (see :class:`~diffgi.garment.body.landmarks.Measurer`).
    """
    b = _Builder(body, clearance)
    lm = b.marks
    up = np.array([0.0, 1.0, 0.0])
    for level, y in (("chest", lm.bust_y), ("waist", lm.waist_y), ("hip", lm.hip_y)):
        c, r = b.ring(y)
        for side, z in (("front", 1.0), ("back", -1.0)):
            b.add(f"{side}_{level}", f"{side.capitalize()} {level}", c, up, [0.0, 0.0, z], r)
    c, r = b.ring(lm.waist_y)
    b.add("waist", "Waist (bands)", c, up, [0.0, 0.0, 1.0], r)
    neck_y = float(lm.shoulder[:, 1].mean()) + 0.06  # metres: the neck's base, above the trapezius
    c, r = b.ring(neck_y)
    b.add("neck_front", "Neck, front", c, up, [0.0, 0.0, 1.0], r)
    b.add("neck_back", "Neck, back", c, up, [0.0, 0.0, -1.0], r)
    head = b.v[(b.v[:, 1] > lm.height * 100 - 25) & (b.part == 0)]
    hc = head.mean(axis=0)
    head_r = float(np.linalg.norm((head - hc)[:, [0, 2]], axis=1).max()) + clearance
    b.add("head_back", "Head, back (hoods)", hc, up, [0.0, 0.0, -1.0], head_r)
    b.add("head_left", "Head, left side (hood halves)", hc, up, [1.0, 0.0, 0.0], head_r)
    b.add("head_right", "Head, right side (hood halves)", hc, up, [-1.0, 0.0, 0.0], head_r)
    for k, (side, arm, leg) in enumerate((("left", LEFT_ARM, LEFT_LEG), ("right", RIGHT_ARM, RIGHT_LEG))):
        sh, wr = lm.shoulder[k] * 100, lm.wrist[k] * 100
        out = _unit([sh[0], 0.0, 0.0])
        b.add(f"{side}_shoulder", f"{side.capitalize()} shoulder", sh - np.array([0.0, 4.0, 0.0]), out, up,
              4.0 + clearance)
        for name, f in (("upper_arm", 0.3), ("forearm", 0.75)):
            c, axis, r = b.limb(arm, sh, wr, f)
            for face, z in (("front", 1.0), ("back", -1.0)):
                b.add(f"{side}_{name}_{face}", f"{side.capitalize()} {name.replace('_', ' ')}, {face}", c, axis,
                      [0.0, 0.0, z], r)
        hip, ankle = b.leg_ends(leg)
        for name, f in (("thigh", 0.3), ("shin", 0.75)):
            c, axis, r = b.limb(leg, hip, ankle, f)
            for face, z in (("front", 1.0), ("back", -1.0)):
                b.add(f"{side}_{name}_{face}", f"{side.capitalize()} {name}, {face}", c, axis, [0.0, 0.0, z], r)
    return b.out

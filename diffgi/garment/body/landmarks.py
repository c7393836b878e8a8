"""Landmarks and measurements of a segmented body mesh, taken as a tailor takes them.

The body stands on ``y = 0`` facing ``+z``, in metres, arms held down and out (A-pose), with a part label per
vertex (:data:`TORSO`, :data:`LEFT_ARM`, ...; the wearer's left is ``+x``). Every measurement is taken on the
mesh itself, so the same code checks a deformed body against the measurements it was asked for:

- crotch: the lowest height at which a horizontal section has a loop around the body's axis;
- armpit: the lowest height at which the torso's loop runs over an arm (the arms join the torso);
- shoulder points: the top of the seam between each arm and the torso;
- waist: the smallest torso girth between a quarter of the way up from the crotch and 10 cm below the armpits;
- bust: the largest torso girth in the 12 cm below the armpits;
- hip: the largest torso girth between 3 cm above the crotch and 10 cm below the waist;
- wrist: the thinnest section of the arm across its axis in the far half of the arm, hand excluded;
- girths are tape measures: the convex hull of the section (:meth:`~.sections.Loop.girth`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.body.sections import Loop, Slicer, torso_loop

TORSO, LEFT_ARM, RIGHT_ARM, LEFT_LEG, RIGHT_LEG = range(5)
PART_NAMES = ("torso", "left_arm", "right_arm", "left_leg", "right_leg")


@dataclass(frozen=True)
class Landmarks:
    """Where a body's measurements are taken (metres; ``left``/``right`` are the wearer's, ``+x`` is left).

    Attributes:
        height: the top of the head.
        crotch_y, hip_y, waist_y, bust_y, armpit_y: heights of those sections.
        shoulder: ``(2, 3)`` left and right shoulder points.
        wrist: ``(2, 3)`` left and right wrist centres.
        girth: ``{"hip", "waist", "bust"}`` tape measures at those heights.
        torso_z: ``{"hip", "waist", "bust"}`` depth (z) of the torso section's centre at those heights.
    """

    height: float
    crotch_y: float
    hip_y: float
    waist_y: float
    bust_y: float
    armpit_y: float
    shoulder: np.ndarray
    wrist: np.ndarray
    girth: dict[str, float]
    torso_z: dict[str, float]

    @property
    def arm_length(self) -> float:
        """Shoulder point to wrist centre, the mean of both arms."""
        return float(np.linalg.norm(self.wrist - self.shoulder, axis=1).mean())

    @property
    def arm_angle(self) -> float:
        """Degrees between the arms (shoulder to wrist, seen from the front) and the vertical, mean of both."""
        d = self.wrist - self.shoulder
        return float(np.degrees(np.arctan2(np.abs(d[:, 0]), -d[:, 1])).mean())

    def measurements(self) -> dict[str, float]:
        """The measurements of :class:`~diffgi.garment.templates.Body` (cm; the arm angle in degrees)."""
        return {
            "height": 100 * self.height, "bust": 100 * self.girth["bust"], "waist": 100 * self.girth["waist"],
            "hip": 100 * self.girth["hip"],
            "shoulder_width": 100 * float(self.shoulder[0, 0] - self.shoulder[1, 0]),
            "arm_length": 100 * self.arm_length, "inseam": 100 * self.crotch_y, "arm_angle": self.arm_angle,
        }


class Measurer:
    """Landmarks of one segmented body mesh.

    Args:
        verts_v3: ``(V, 3)`` metres.
        faces_f3: ``(F, 3)`` a closed manifold mesh.
        part_v: ``(V,)`` part label of every vertex (:data:`TORSO` ... :data:`RIGHT_LEG`).

    Raises:
        ValueError: a mesh whose sections do not look like a standing body (no crotch, no armpits, no arms).
    """

    def __init__(self, verts_v3: np.ndarray, faces_f3: np.ndarray, part_v: np.ndarray) -> None:
        self.verts = np.asarray(verts_v3, dtype=np.float64)
        self.part = np.asarray(part_v)
        if len(self.part) != len(self.verts):
            raise ValueError(f"{len(self.part)} part labels for {len(self.verts)} vertices")
        self.slicer = Slicer(self.verts, faces_f3)

    # -- torso sections ------------------------------------------------------------------------------------
    def torso(self, y: float) -> Loop | None:
        """The torso's loop at height ``y`` (``None`` below the crotch)."""
        return torso_loop(self.slicer.horizontal(y))

    def _girths(self, lo: float, hi: float, step: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
        ys = np.arange(lo, hi + 1e-9, step)
        g = np.array([lp.girth() if (lp := self.torso(float(y))) is not None else np.nan for y in ys])
        return ys, g

    def _extreme(self, lo: float, hi: float, largest: bool) -> tuple[float, float]:
        """``(y, girth)`` of the largest or smallest torso girth in ``[lo, hi]`` (5 mm steps, then 1 mm)."""
        ys, g = self._girths(lo, hi)
        if np.isnan(g).all():
            raise ValueError(f"the body has no torso between y = {lo:.3f} and {hi:.3f} m")
        k = int(np.nanargmax(g) if largest else np.nanargmin(g))
        ys2, g2 = self._girths(max(lo, ys[k] - 0.005), min(hi, ys[k] + 0.005), 0.001)
        k2 = int(np.nanargmax(g2) if largest else np.nanargmin(g2))
        return float(ys2[k2]), float(g2[k2])

    def _bisect(self, lo: float, hi: float, above) -> float:
        """The height where ``above(y)`` turns true, between ``lo`` (false) and ``hi`` (true), to 0.5 mm."""
        if above(lo) or not above(hi):
            raise ValueError(f"no change between y = {lo:.3f} and {hi:.3f} m; is this a standing body in A-pose?")
        while hi - lo > 5e-4:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if above(mid) else (mid, hi)
        return 0.5 * (lo + hi)

    def _touches_arm(self, y: float) -> bool:
        lp = self.torso(y)
        return lp is not None and bool(np.isin(self.part[lp.edges_n2], (LEFT_ARM, RIGHT_ARM)).all(axis=1).any())

    # -- arms ----------------------------------------------------------------------------------------------
    def shoulder_point(self, arm: int) -> np.ndarray:
        """The top of the seam between an arm and the torso (``(3,)`` metres)."""
        e = self.slicer.edges
        pa, pb = self.part[e[:, 0]], self.part[e[:, 1]]
        seam = e[((pa == arm) & (pb == TORSO)) | ((pb == arm) & (pa == TORSO))]
        if not len(seam):
            raise ValueError(f"the body's {PART_NAMES[arm]} does not join its torso")
        mid = 0.5 * (self.verts[seam[:, 0]] + self.verts[seam[:, 1]])
        return mid[np.argmax(mid[:, 1])]

    def wrist(self, arm: int, shoulder: np.ndarray) -> np.ndarray:
        """The centre of the thinnest arm section across the arm's axis, between 55% and 85% of the way from the
        shoulder to the fingertips."""
        v = self.verts[self.part == arm]
        if len(v) < 10:
            raise ValueError(f"the body has no {PART_NAMES[arm]}")
        tip = v[np.argmax(np.linalg.norm(v - shoulder, axis=1))]
        axis = (tip - shoulder) / np.linalg.norm(tip - shoulder)
        reach = float((tip - shoulder) @ axis)
        best: tuple[float, np.ndarray] | None = None
        for f in np.linspace(0.55, 0.85, 31):
            centre = shoulder + f * reach * axis
            loops = [lp for lp in self.slicer.loops(axis, float(centre @ axis))
                     if np.linalg.norm(lp.centroid - centre) < 0.08]
            if loops:
                lp = min(loops, key=lambda lp: np.linalg.norm(lp.centroid - centre))
                g = lp.girth(axis)
                if best is None or g < best[0]:
                    best = (g, lp.centroid)
        if best is None:
            raise ValueError(f"the body's {PART_NAMES[arm]} has no section across its axis")
        return best[1]

    # -- all -----------------------------------------------------------------------------------------------
    def landmarks(self) -> Landmarks:
        """All landmarks; about 0.5 s for a 24k-vertex body."""
        height = float(self.verts[:, 1].max())
        crotch = self._bisect(0.2 * height, 0.65 * height, lambda y: self.torso(y) is not None)
        shoulder = np.stack([self.shoulder_point(LEFT_ARM), self.shoulder_point(RIGHT_ARM)])
        armpit = self._bisect(crotch + 0.1, float(shoulder[:, 1].min()), self._touches_arm)
        waist_y, waist = self._extreme(crotch + 0.25 * (armpit - crotch), armpit - 0.10, largest=False)
        bust_y, bust = self._extreme(armpit - 0.12, armpit - 0.01, largest=True)
        hip_y, hip = self._extreme(crotch + 0.03, waist_y - 0.10, largest=True)
        wrist = np.stack([self.wrist(LEFT_ARM, shoulder[0]), self.wrist(RIGHT_ARM, shoulder[1])])
        z = {k: float(self.torso(y).centroid[2]) for k, y in (("hip", hip_y), ("waist", waist_y), ("bust", bust_y))}
        return Landmarks(height, crotch, hip_y, waist_y, bust_y, armpit, shoulder, wrist,
                         {"hip": hip, "waist": waist, "bust": bust}, z)

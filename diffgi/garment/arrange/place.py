"""Placing one panel at an arrangement point: a point, an orientation and a wrap, as CLO arranges.

The panel's ``anchor`` (a point of its 2D frame, by default the centre of its bounding box) goes onto the
arrangement point; its 2D direction ``up_2d`` turns to the point's ``up``; it faces out (its ``+z`` along the
point's normal: the panel seen from outside, as the templates draw panels) or, with ``inside``, faces the body
(seen from inside, mirrored left for right: how some CAD and GarmentCode files draw back panels); and with
``wrap`` it is bent on the point's cylinder (:class:`~diffgi.garment.pattern.Wrap`), the line through the anchor
along ``up_2d`` staying on the point.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from diffgi.garment.arrange.points import ArrangementPoint
from diffgi.garment.pattern import Panel, Wrap


def bounding_centre(panel: Panel) -> tuple[float, float]:
    """The centre of the panel's outline's bounding box (cm, 2D)."""
    o = panel.outline()
    return tuple(float(x) for x in 0.5 * (o.min(axis=0) + o.max(axis=0)))  # type: ignore[return-value]


def frame(point: ArrangementPoint, up_2d=(0.0, 1.0), inside: bool = False) -> np.ndarray:
    """``(3, 3)`` rotation taking the panel's 2D frame (``x``, ``y``, its normal ``z``) to the world for this
    placement."""
    u2 = np.asarray(up_2d, dtype=np.float64)
    n2 = np.linalg.norm(u2)
    if not np.isfinite(n2) or n2 == 0:
        raise ValueError(f"the panel's up direction must be a non-zero 2D vector, got {tuple(up_2d)}")
    u2 = u2 / n2
    right2 = np.array([u2[1], -u2[0]])  # the 2D direction that goes to the panel's right, seen from its +z
    z = -point.normal if inside else point.normal
    right3 = np.cross(point.up, z)
    # a 2D vector (a, b) = a * right2 + b * u2 in the panel goes to a * right3 + b * up in the world
    basis2 = np.stack([right2, u2], axis=1)  # columns: right2, u2
    inv = np.linalg.inv(basis2)  # 2D -> (a, b)
    m = np.stack([right3, point.up], axis=1) @ inv  # (3, 2): 2D x, y -> world
    return np.column_stack([m, z])


def euler_xyz(rot_33: np.ndarray) -> tuple[float, float, float]:
    """XYZ Euler angles (degrees, the convention of :attr:`Panel.rotation`) of a rotation matrix."""
    import warnings

    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():  # gimbal lock (a panel turned 90 degrees about y): the angles still give rot_33
        warnings.simplefilter("ignore", UserWarning)
        return tuple(float(a) for a in Rotation.from_matrix(rot_33).as_euler("xyz", degrees=True))  # type: ignore


@dataclass(frozen=True)
class Placement:
    """Where a panel starts: its rotation (``(3, 3)``, 2D frame to world), translation (cm) and wrap."""

    rotation: np.ndarray
    translation: np.ndarray
    wrap: Wrap | None

    def positions(self, uv_n2: np.ndarray) -> np.ndarray:
        """``(N, 3)`` world positions (cm) of ``(N, 2)`` pattern points at this placement."""
        uv = np.asarray(uv_n2, dtype=np.float64)
        local = self.wrap.bend(uv) if self.wrap is not None else np.c_[uv, np.zeros(len(uv))]
        return local @ self.rotation.T + self.translation

    def apply(self, panel: Panel) -> Panel:
        """The panel with this placement (its ``translation``, ``rotation`` as XYZ Euler degrees, and ``wrap``)."""
        return replace(panel, translation=tuple(float(x) for x in self.translation),
                       rotation=euler_xyz(self.rotation), wrap=self.wrap)


def place(panel: Panel, point: ArrangementPoint, *, up_2d=(0.0, 1.0), inside: bool = False,
          anchor: tuple[float, float] | None = None, wrap: bool = True, shift_up: float = 0.0) -> Panel:
    """The panel placed at ``point`` (see the module docstring).

    Args:
        panel: the panel (its outline in cm).
        point: where it goes (:func:`~diffgi.garment.arrange.points.arrangement_points`).
        up_2d: the panel's 2D direction that points up the body part (the torso's up, a sleeve's cap end).
        inside: the panel faces the body (mirrored), see the module docstring.
        anchor: the panel's 2D point put on the arrangement point (default: its bounding box's centre).
        wrap: bend it on the point's cylinder; flat (tangent at the point) otherwise.
        shift_up: cm to move the placement along the point's ``up`` (e.g. a bodice's top to the shoulders).

    Returns:
        The panel with its ``translation``, ``rotation`` and ``wrap`` set (outline, seams and marks unchanged).

    Raises:
        ValueError: a zero ``up_2d``.
    """
    a2 = anchor if anchor is not None else bounding_centre(panel)
    return placement(point, a2, up_2d=up_2d, inside=inside, wrap=wrap, shift_up=shift_up).apply(panel)


def placement(point: ArrangementPoint, anchor: tuple[float, float], *, up_2d=(0.0, 1.0), inside: bool = False,
              wrap: bool = True, shift_up: float = 0.0, radius: float | None = None,
              cone: tuple[tuple[float, float], float] | None = None) -> Placement:
    """The :class:`Placement` :func:`place` gives a panel whose ``anchor`` goes on ``point``; ``radius`` (cm, at
    least the point's) widens its cylinder, e.g. so that a wide panel does not wrap past the body's sides.

    ``cone = (apex, sine)`` rolls a ring sector onto a cone instead (:class:`~diffgi.garment.pattern.Wrap`): its
    axis along the point's up, through the point's cylinder axis, ``anchor`` (on the ring's middle, below the
    apex) staying put."""
    if cone is None and radius is not None and radius > point.radius:
        point = replace(point, radius=float(radius), position=point.centre + float(radius) * point.normal)
    rot = frame(point, up_2d, inside)
    target = point.position + shift_up * point.up
    translation = target - rot @ np.array([anchor[0], anchor[1], 0.0])
    u2 = np.asarray(up_2d, dtype=np.float64)
    bend = None
    if cone is not None:
        apex, sine = cone
        r = float(np.linalg.norm(np.asarray(anchor) - np.asarray(apex))) * float(sine)
        angle = float(np.degrees(np.arctan2(-u2[1], -u2[0])))  # from the apex down the piece's middle
        bend = Wrap(-r if inside else r, (float(apex[0]), float(apex[1])), angle, float(sine))
    elif wrap:
        bend = Wrap(-point.radius if inside else point.radius, (float(anchor[0]), float(anchor[1])),
                    float(np.degrees(np.arctan2(u2[1], u2[0]))))
    return Placement(rot, translation, bend)

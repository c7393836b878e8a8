"""The mannequin drapes are made on: GarmentCode's average body deformed to measurements (:mod:`.scan`, the
default), or the manifold3d dress form (:mod:`.dress_form`); their landmarks and measurements (:mod:`.landmarks`)."""

from __future__ import annotations

from diffgi.garment.body.dress_form import (
    DEPTH_RATIO,
    dress_form,
    ellipse_circumference,
    save_body,
    semi_axes,
    torso_circumference,
)
from diffgi.garment.body.scan import SegmentedBody, average_body, average_measurements, deformed_body, drafted_on
from diffgi.garment.templates import Body
from diffgi.mesh import UVMesh

KINDS = ("realistic", "dress_form")


def mannequin(body: Body = Body(), kind: str = "realistic", segments: int = 48) -> UVMesh:
    """The mannequin for ``body`` (metres, standing on ``y = 0`` facing ``+z``, outward-wound, watertight).

    Args:
        body: measurements in cm and the arm angle.
        kind: ``"realistic"`` (GarmentCode's average body deformed to the measurements, 2-3 s the first
            time for a body, then kept) or ``"dress_form"`` (cylinders and hulls, manifold3d).
        segments: circular resolution of the dress form (unused by the realistic body).

    Raises:
        ValueError: an unknown kind, or measurements the realistic body cannot take (out of order or range).
    """
    if kind == "realistic":
        return deformed_body(body).mesh()
    if kind == "dress_form":
        return dress_form(body, segments)
    raise ValueError(f"unknown mannequin {kind!r}; choose one of {', '.join(KINDS)}")


__all__ = ["DEPTH_RATIO", "KINDS", "SegmentedBody", "average_body", "average_measurements", "deformed_body",
           "drafted_on", "dress_form", "ellipse_circumference", "mannequin", "save_body", "semi_axes",
           "torso_circumference"]

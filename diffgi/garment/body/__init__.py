"""The mannequin: the manifold3d dress form built from measurements (:mod:`.dress_form`)."""

from diffgi.garment.body.dress_form import (
    DEPTH_RATIO,
    ellipse_circumference,
    mannequin,
    save_body,
    semi_axes,
    torso_circumference,
)

__all__ = ["DEPTH_RATIO", "ellipse_circumference", "mannequin", "save_body", "semi_axes", "torso_circumference"]

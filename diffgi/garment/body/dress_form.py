"""The dress form: a simple mannequin from body measurements, built with manifold3d.

The body stands on ``y = 0`` facing ``+z``, in metres, arms held
``arm_angle`` degrees out from the sides. The torso is a union of convex
hulls of elliptic sections at the hip, waist, bust and shoulder heights
(so the waist stays narrower than its neighbours); arms and legs are hulls of
spheres along their bones; neck and head close it. The result is watertight.
"""

from __future__ import annotations

import os
from dataclasses import asdict

import numpy as np

from diffgi.garment.templates import Body
from diffgi.mesh import UVMesh

DEPTH_RATIO = 0.72  # depth over width of torso sections


def ellipse_circumference(a: float, b: float) -> float:
    """Ramanujan's approximation of the perimeter of an ellipse with semi-axes ``a`` and ``b``."""
    h = ((a - b) / (a + b)) ** 2
    return float(np.pi * (a + b) * (1 + 3 * h / (10 + np.sqrt(4 - 3 * h))))


def semi_axes(circumference: float, ratio: float = DEPTH_RATIO) -> tuple[float, float]:
    """Semi-axes ``(width / 2, depth / 2)`` of an ellipse of this circumference and depth ratio."""
    unit = ellipse_circumference(1.0, ratio)
    a = circumference / unit
    return a, a * ratio


def _section(manifold, y: float, circumference_cm: float, thickness: float = 0.03, segments: int = 48):
    """A flat elliptic lens at height ``y`` (metres) with the given circumference (rounded rim)."""
    a, b = semi_axes(circumference_cm / 100.0)
    return manifold.Manifold.sphere(1.0, segments).scale([a, thickness, b]).translate([0.0, y, 0.0])


def _capsule(manifold, points: list[np.ndarray], radii: list[float], segments: int = 32):
    """Hull of spheres (a smooth limb)."""
    spheres = [manifold.Manifold.sphere(r, segments).translate(list(map(float, p))) for p, r in zip(points, radii,
                                                                                                     strict=True)]
    return manifold.Manifold.batch_hull(spheres)


def dress_form(body: Body = Body(), segments: int = 48) -> UVMesh:
    """A watertight dress-form mesh for the measurements (metres, facing ``+z``).

    Args:
        body: measurements in cm and the arm angle.
        segments: circular resolution of the sections and limbs.

    Returns:
        A :class:`~diffgi.mesh.UVMesh` (no UVs), one group ``"body"``.
    """
    import manifold3d as m3d

    cm = 0.01
    y_hip, y_waist = body.hip_height * cm, body.waist_height * cm
    y_sh = body.shoulder_height * cm
    y_bust = y_waist + 0.55 * (y_sh - y_waist)
    y_crotch = body.inseam * cm
    shoulder_circ = 0.9 * body.bust
    y_chest = y_bust + 0.5 * (y_sh - 0.05 - y_bust)
    sections = [
        (y_crotch + 0.03, 0.92 * body.hip),
        (y_hip, body.hip),
        (0.5 * (y_hip + y_waist), 0.5 * (body.hip + body.waist) + 1.0),
        (y_waist, body.waist),
        (0.5 * (y_waist + y_bust), 0.5 * (body.waist + body.bust) - 1.0),
        (y_bust, body.bust),
        (y_chest, 0.5 * (body.bust + shoulder_circ) + 1.0),
        (y_sh - 0.05, shoulder_circ),
    ]
    slabs = [_section(m3d, y, c, segments=segments) for y, c in sections]
    torso = m3d.Manifold.batch_boolean(
        [m3d.Manifold.batch_hull([a, b]) for a, b in zip(slabs[:-1], slabs[1:], strict=True)], m3d.OpType.Add
    )
    # shoulders: a rounded cap across the shoulder line
    sh_half = body.shoulder_width / 2 * cm
    cap = _capsule(m3d, [np.array([-sh_half + 0.04, y_sh - 0.05, 0.0]), np.array([sh_half - 0.04, y_sh - 0.05, 0.0])],
                   [0.055, 0.055], segments)
    neck = _capsule(m3d, [np.array([0.0, y_sh - 0.04, 0.0]), np.array([0.0, y_sh + 0.08, 0.0])], [0.058, 0.055],
                    segments)
    head = m3d.Manifold.sphere(0.095, segments).scale([1.0, 1.2, 1.05]).translate([0.0, y_sh + 0.2, 0.01])
    parts = [torso, cap, neck, head]
    a = np.radians(body.arm_angle)
    upper, lower = 0.45 * body.arm_length * cm, 0.55 * body.arm_length * cm
    for sign in (1.0, -1.0):
        start = np.array([sign * (sh_half - 0.035), y_sh - 0.06, 0.0])
        direction = np.array([sign * np.sin(a), -np.cos(a), 0.0])
        elbow = start + upper * direction
        wrist = elbow + lower * direction
        parts.append(_capsule(m3d, [start, elbow, wrist], [0.042, 0.034, 0.027], segments))
        hip_joint = np.array([sign * 0.25 * semi_axes(body.hip * cm)[0] * 2, y_crotch + 0.06, 0.0])
        knee = np.array([sign * 0.1, 0.5 * y_crotch, 0.0])
        ankle = np.array([sign * 0.1, 0.08, 0.0])
        thigh_r = semi_axes(0.6 * body.hip * cm)[0] * 0.75
        parts.append(_capsule(m3d, [hip_joint, knee, ankle], [thigh_r, 0.055, 0.04], segments))
        parts.append(_capsule(m3d, [ankle, ankle + [0, -0.05, 0.12]], [0.04, 0.03], segments))
    solid = m3d.Manifold.batch_boolean(parts, m3d.OpType.Add)
    mesh = solid.to_mesh()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    verts[:, 1] -= verts[:, 1].min()  # stand on the floor
    return UVMesh(verts_v3=verts, faces_f3=faces, group_names=["body"])


def torso_circumference(mesh: UVMesh, y: float) -> float:
    """Circumference (metres) of the body's section at height ``y`` around the vertical axis (arms left out)."""
    import trimesh
    from shapely.geometry import MultiLineString, Point
    from shapely.ops import polygonize, unary_union

    tm = trimesh.Trimesh(mesh.verts_v3, mesh.faces_f3, process=False)
    lines = trimesh.intersections.mesh_plane(tm, plane_normal=[0, 1, 0], plane_origin=[0, y, 0])
    if len(lines) == 0:
        raise ValueError(f"the body has no section at y = {y}")
    segs = np.round(lines[:, :, [0, 2]], 7)  # shared ends computed from two faces: make them equal
    for poly in polygonize(unary_union(MultiLineString(segs.tolist()))):
        if poly.contains(Point(0.0, 0.0)):
            return float(poly.exterior.length)
    raise ValueError(f"no section at y = {y} surrounds the body's axis")


def save_body(path: str | os.PathLike[str], body: Body = Body()) -> UVMesh:
    """Build the dress form and write it as OBJ with its measurements in a comment line."""
    from diffgi.obj_io import write_obj

    mesh = dress_form(body)
    write_obj(path, mesh, comment=f"body {asdict(body)}")
    return mesh

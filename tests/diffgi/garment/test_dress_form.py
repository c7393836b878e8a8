"""The dress form: watertight, to measure, standing on the floor facing +z."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import REPO

from diffgi.garment.body import dress_form, torso_circumference
from diffgi.garment.templates import Body
from diffgi.metrics import point_to_surface
from diffgi.obj_io import read_obj


@pytest.mark.parametrize("body", [Body(), Body(height=182, bust=104, waist=90, hip=106, shoulder_width=45)])
def test_mannequin_is_watertight_and_to_measure(body):
    mesh = dress_form(body)
    tm = trimesh.Trimesh(mesh.verts_v3, mesh.faces_f3, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0.03
    assert mesh.verts_v3[:, 1].min() == pytest.approx(0.0)
    assert mesh.verts_v3[:, 1].max() == pytest.approx(body.height / 100, rel=0.05)
    y_w, y_sh = body.waist_height / 100, body.shoulder_height / 100
    for y, target in ((body.hip_height / 100, body.hip), (y_w, body.waist), (y_w + 0.55 * (y_sh - y_w), body.bust)):
        assert torso_circumference(mesh, y) * 100 == pytest.approx(target, rel=0.03)


def test_faces_forward_with_arms_out():
    mesh = dress_form(Body(arm_angle=45))
    v = mesh.verts_v3
    feet = v[v[:, 1] < 0.05]
    assert feet[:, 2].max() > 0.1  # toes point to +z
    hands = v[(v[:, 1] > 0.9) & (np.abs(v[:, 0]) > 0.45)]
    assert len(hands) and np.abs(v[:, 0]).max() > 0.5  # arms held out from the sides


def _same_surface(a, b, tol: float = 1e-3) -> None:
    """``a`` and ``b`` are the same surface within ``tol`` metres: area, volume, box and both one-sided distances.

    The face arrays themselves depend on the meshing kernel's tie-breaking; that exact output is pinned and checked
    by ``tests/test_fingerprints.py``.
    """
    ta = trimesh.Trimesh(a.verts_v3, a.faces_f3, process=False)
    tb = trimesh.Trimesh(b.verts_v3, b.faces_f3, process=False)
    assert tb.is_watertight
    assert tb.area == pytest.approx(ta.area, rel=1e-3) and tb.volume == pytest.approx(ta.volume, rel=1e-3)
    assert np.abs(ta.bounds - tb.bounds).max() < tol
    for x, y in ((a, b), (b, a)):  # every vertex of one lies on the other (split finely: long faces slow the search)
        v, f = trimesh.remesh.subdivide_to_size(y.verts_v3, y.faces_f3, max_edge=0.02)
        assert point_to_surface(x.verts_v3, v, f).max() < tol


def test_shipped_default_body_matches_its_generator():
    shipped = read_obj(REPO / "resources" / "body" / "default_body.obj")
    _same_surface(shipped, dress_form(Body()))


def test_the_surface_comparison_sees_a_changed_body():
    shipped = read_obj(REPO / "resources" / "body" / "default_body.obj")
    with pytest.raises(AssertionError):
        _same_surface(shipped, dress_form(Body(waist=72)))

"""The mannequin: watertight, to measure, standing on the floor facing +z."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import REPO

from diffgi.garment.body import mannequin, torso_circumference
from diffgi.garment.templates import Body
from diffgi.obj_io import read_obj


@pytest.mark.parametrize("body", [Body(), Body(height=182, bust=104, waist=90, hip=106, shoulder_width=45)])
def test_mannequin_is_watertight_and_to_measure(body):
    mesh = mannequin(body)
    tm = trimesh.Trimesh(mesh.verts_v3, mesh.faces_f3, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0.03
    assert mesh.verts_v3[:, 1].min() == pytest.approx(0.0)
    assert mesh.verts_v3[:, 1].max() == pytest.approx(body.height / 100, rel=0.05)
    y_w, y_sh = body.waist_height / 100, body.shoulder_height / 100
    for y, target in ((body.hip_height / 100, body.hip), (y_w, body.waist), (y_w + 0.55 * (y_sh - y_w), body.bust)):
        assert torso_circumference(mesh, y) * 100 == pytest.approx(target, rel=0.03)


def test_faces_forward_with_arms_out():
    mesh = mannequin(Body(arm_angle=45))
    v = mesh.verts_v3
    feet = v[v[:, 1] < 0.05]
    assert feet[:, 2].max() > 0.1  # toes point to +z
    hands = v[(v[:, 1] > 0.9) & (np.abs(v[:, 0]) > 0.45)]
    assert len(hands) and np.abs(v[:, 0]).max() > 0.5  # arms held out from the sides


def test_shipped_default_body_matches_its_generator():
    shipped = read_obj(REPO / "resources" / "body" / "default_body.obj")
    made = mannequin(Body())
    assert np.array_equal(shipped.faces_f3, made.faces_f3)
    assert np.abs(shipped.verts_v3 - made.verts_v3).max() < 1e-6


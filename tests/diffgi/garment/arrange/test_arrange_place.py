"""Arrangement points on the body, and a panel placed and wrapped at one."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from diffgi.garment import templates as T
from diffgi.garment.arrange.auto import body_points
from diffgi.garment.arrange.place import bounding_centre, place
from diffgi.garment.body import mannequin
from diffgi.garment.collision import BodyCollider
from diffgi.garment.layout import panel_positions
from diffgi.garment.pattern import Edge, Panel, Wrap

SQUARE = Panel("sq", ((0.0, 0.0), (30.0, 0.0), (30.0, 40.0), (0.0, 40.0)), (Edge(),) * 4)


@pytest.fixture(scope="module")
def points():
    return body_points(T.Body())


def test_every_point_is_named_off_the_body_and_on_its_side(points):
    expected = {f"{s}_{lv}" for s in ("front", "back") for lv in ("chest", "waist", "hip")} | {
        "waist", "neck_front", "neck_back", "head_back", "head_left", "head_right"} | {
        f"{side}_{p}_{f}" for side in ("left", "right") for p in ("upper_arm", "forearm", "thigh", "shin")
        for f in ("front", "back")} | {"left_shoulder", "right_shoulder"}
    assert set(points) == expected
    collider = BodyCollider(mannequin(), samples=100_000, seed=2)
    pos = np.stack([p.position for p in points.values()]) / 100
    gap = collider.signed_distance(pos)
    assert (gap > 0.01).all()  # outside the body, about the clearance off it
    for name, p in points.items():
        assert np.linalg.norm(p.normal) == pytest.approx(1) and abs(np.dot(p.normal, p.up)) < 1e-9
        assert np.linalg.norm(p.position - p.centre) == pytest.approx(p.radius)
        if name.startswith("left_"):
            assert p.position[0] > 5
        if name.startswith("right_"):
            assert p.position[0] < -5
        if "front" in name:
            assert p.normal[2] > 0.9
        if "back" in name:
            assert p.normal[2] < -0.9
    assert points["front_waist"].radius < points["front_hip"].radius  # the waist is the narrowest
    assert points["left_upper_arm_front"].up[1] > 0.5  # a sleeve's up runs towards the shoulder


def test_a_panel_placed_flat_faces_out_with_its_anchor_on_the_point(points):
    p = points["front_chest"]
    placed = place(SQUARE, p, wrap=False)
    c = np.asarray(bounding_centre(SQUARE))
    assert np.allclose(panel_positions(placed, c[None], 1.0)[0], p.position)
    corners = panel_positions(placed, np.array(SQUARE.vertices), 1.0)
    normal = np.cross(corners[1] - corners[0], corners[3] - corners[0])
    assert np.dot(normal / np.linalg.norm(normal), p.normal) == pytest.approx(1.0)
    assert corners[1, 0] > corners[0, 0]  # a front's +x is the wearer's left (+x)
    back = panel_positions(place(SQUARE, points["back_chest"], wrap=False), np.array(SQUARE.vertices), 1.0)
    assert back[1, 0] < back[0, 0]  # seen from outside at the back, +x goes to the wearer's right
    inside = panel_positions(place(SQUARE, points["back_chest"], wrap=False, inside=True),
                             np.array(SQUARE.vertices), 1.0)
    assert inside[1, 0] > inside[0, 0]  # seen from inside: mirrored


def test_a_wrapped_panel_lies_on_the_cylinder_and_keeps_its_lengths(points):
    p = points["front_hip"]
    placed = place(SQUARE, p, shift_up=-5.0)
    line = np.stack([np.linspace(0, 30, 61), np.full(61, 20.0)], axis=1)  # across the panel
    xyz = panel_positions(placed, line, 1.0)
    axis_pt = p.centre + (-5.0) * p.up
    r = np.linalg.norm((xyz - axis_pt)[:, [0, 2]], axis=1)
    assert np.allclose(r, p.radius, atol=1e-6)
    arc = np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()
    assert arc == pytest.approx(30.0, rel=1e-3)
    down = panel_positions(placed, np.array([[5.0, 0.0], [5.0, 40.0]]), 1.0)
    assert np.linalg.norm(down[1] - down[0]) == pytest.approx(40.0)  # along the axis: straight
    wrapped_inside = place(SQUARE, points["back_hip"], inside=True)
    xyz = panel_positions(wrapped_inside, line, 1.0)
    c = points["back_hip"].centre
    assert np.allclose(np.linalg.norm((xyz - c)[:, [0, 2]], axis=1), points["back_hip"].radius, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.floats(2.0, 80.0), st.floats(-180.0, 180.0), st.floats(-30.0, 30.0), st.floats(-30.0, 30.0))
def test_the_wrap_is_an_isometry(radius, angle, cx, cy):
    w = Wrap(radius, (cx, cy), angle)
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-40, 40, (2, 2))
    t = np.linspace(0, 1, 4001)[:, None]
    seg = a + t * (b - a)
    bent = w.bend(seg)
    assert np.linalg.norm(np.diff(bent, axis=0), axis=1).sum() == pytest.approx(np.linalg.norm(b - a), rel=1e-4)
    on_axis = np.array([[cx, cy]]) + np.array([[np.cos(np.radians(angle)), np.sin(np.radians(angle))]]) * 7.0
    assert np.allclose(w.bend(on_axis), np.c_[on_axis, [0.0]], atol=1e-9)


def test_a_zero_up_direction_is_refused(points):
    with pytest.raises(ValueError, match="up direction"):
        place(SQUARE, points["front_hip"], up_2d=(0.0, 0.0))


@settings(max_examples=40, deadline=None)
@given(st.floats(5.0, 40.0), st.floats(0.2, 1.0), st.floats(-180.0, 180.0), st.floats(-30.0, 30.0))
def test_the_cone_wrap_is_an_isometry_that_makes_rings_circles(radius, sine, angle, cx):
    """A ring sector (a circle skirt's piece) rolled onto a cone: lengths kept, every ring about the apex a circle
    about the cone's axis, ``sine`` times its radius, and the middle line's fixed point where it was."""
    w = Wrap(radius, (cx, 3.0), angle, sine)
    d = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    e = np.array([d[1], -d[0]])
    rho0 = radius / sine
    rng = np.random.default_rng(1)
    for rho in (0.6 * rho0, rho0, 2.5 * rho0):
        th = np.linspace(-0.5, 0.5, 2001) * min(np.pi * sine, 2.0)  # within the sector the cone can hold
        ring = np.array([cx, 3.0]) + rho * (np.cos(th)[:, None] * d + np.sin(th)[:, None] * e)
        bent = w.bend(ring)
        assert np.linalg.norm(np.diff(bent, axis=0), axis=1).sum() == pytest.approx(rho * np.ptp(th), rel=1e-4)
        along = (bent[:, :2] - [cx, 3.0]) @ d
        assert np.ptp(along) < 1e-6  # a plane across the axis
        axis_pt = np.r_[np.array([cx, 3.0]) + along[0] * d, -radius]
        off = bent - axis_pt
        off -= np.outer(off[:, :2] @ d, np.r_[d, 0.0])
        assert np.allclose(np.linalg.norm(off, axis=1), rho * sine, atol=1e-6)
    a, b = np.array([cx, 3.0]) + rho0 * d + rng.uniform(-5, 5, (2, 2))  # a straight cut near the middle
    seg = a + np.linspace(0, 1, 4001)[:, None] * (b - a)
    assert np.linalg.norm(np.diff(w.bend(seg), axis=0), axis=1).sum() == pytest.approx(np.linalg.norm(b - a), rel=1e-4)
    fixed = np.array([[cx, 3.0]]) + rho0 * d
    assert np.allclose(w.bend(fixed), np.c_[fixed, [0.0]], atol=1e-9)

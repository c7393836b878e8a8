"""Plane sections of closed meshes: loops found from the topology, tape-measure girths."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from diffgi.garment.body.sections import Slicer, contains, torso_loop


def _cylinder(radius: float, x: float = 0.0, sections: int = 64) -> trimesh.Trimesh:
    c = trimesh.creation.cylinder(radius=radius, height=1.0, sections=sections)
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis along y
    c.apply_translation([x, 0.5, 0.0])
    return c


def test_a_cylinder_is_cut_in_one_loop_of_its_perimeter():
    c = _cylinder(0.1)
    loops = Slicer(c.vertices, c.faces).horizontal(0.37)
    assert len(loops) == 1
    lp = loops[0]
    polygon = 2 * 64 * 0.1 * np.sin(np.pi / 64)  # the 64-gon's perimeter
    assert lp.perimeter == pytest.approx(polygon, rel=1e-9)
    assert lp.girth() == pytest.approx(polygon, rel=1e-9)  # convex: the tape follows it
    assert np.allclose(lp.centroid, [0.0, 0.37, 0.0], atol=1e-9)
    assert np.allclose(lp.points_n3[:, 1], 0.37)
    assert Slicer(c.vertices, c.faces).horizontal(1.5) == []


def test_two_legs_give_two_loops_and_no_torso_loop_between_them():
    legs = trimesh.util.concatenate([_cylinder(0.06, -0.1), _cylinder(0.06, 0.1)])
    loops = Slicer(legs.vertices, legs.faces).horizontal(0.5)
    assert len(loops) == 2
    assert torso_loop(loops) is None
    assert torso_loop(loops, axis_x=0.1) is not None


def test_the_girth_bridges_a_hollow_the_perimeter_follows():
    # a section shaped like a "C": the tape around it is shorter than its outline
    import shapely.geometry as sg

    ring = sg.Point(0, 0).buffer(0.1, 32).difference(sg.box(-0.03, 0.0, 0.2, 0.2))
    mesh = trimesh.creation.extrude_polygon(ring, 1.0)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    lp = Slicer(mesh.vertices, mesh.faces).horizontal(0.5)[0]
    assert lp.girth() < lp.perimeter - 0.05
    assert contains(lp, -0.05, 0.05) and not contains(lp, 0.05, -0.05)  # the cut-out lies at z < 0


def test_an_open_mesh_is_refused():
    c = _cylinder(0.1)
    keep = np.ones(len(c.faces), dtype=bool)
    side = np.flatnonzero(np.abs(c.triangles_center[:, 1] - 0.5) < 0.4)
    keep[side[0]] = False  # a hole in the side wall
    with pytest.raises(ValueError, match="closed loops"):
        Slicer(c.vertices, c.faces[keep]).horizontal(float(c.triangles_center[side[0], 1]))


def test_edges_are_indexed_as_numpy_unique_rows_and_oblique_cuts_agree_with_trimesh():
    """The edge index (one integer key per edge) gives np.unique(axis=0)'s rows; an oblique plane's loops are
    trimesh's section of the same mesh."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
    s = Slicer(mesh.vertices, mesh.faces)
    f = mesh.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, inverse = np.unique(e, axis=0, return_inverse=True)
    assert np.array_equal(s.edges, edges) and np.array_equal(s.face_edges, inverse.reshape(3, -1).T)
    normal, offset = np.array([0.3, 0.8, 0.1]), 0.05  # the plane x . normal / |normal| = offset
    unit = normal / np.linalg.norm(normal)
    loops = s.loops(normal, offset)
    ref = mesh.section(plane_origin=offset * unit, plane_normal=normal)
    assert len(loops) == 1 and loops[0].perimeter == pytest.approx(ref.length, rel=1e-9)
    assert np.allclose(loops[0].points_n3 @ unit, offset)

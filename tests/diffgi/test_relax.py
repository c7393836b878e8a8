"""The isometric relax: edges back to their pattern lengths, rigid motions kept, bad input refused."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi.mesh import UVMesh
from diffgi.relax import EdgeRelax, rest_edges, stretch


def _sheet(n: int = 24, cm: float = 2.0) -> UVMesh:
    """A flat ``n x n`` grid panel, ``cm`` apart in the pattern, laid out flat in 3D at its pattern size."""
    u, v = np.meshgrid(np.arange(n) * cm, np.arange(n) * cm, indexing="ij")
    uv = np.stack([u.ravel(), v.ravel()], 1)
    k = np.arange(n * n).reshape(n, n)
    a, b, c, d = k[:-1, :-1].ravel(), k[1:, :-1].ravel(), k[1:, 1:].ravel(), k[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    verts = np.c_[uv / 100.0, np.zeros(len(uv))]
    return UVMesh(verts, faces, uv, faces.copy(), np.zeros(len(faces), np.int64), ["panel"])


def _cylinder(mesh: UVMesh, radius: float = 0.15) -> np.ndarray:
    """The sheet rolled isometrically onto a cylinder (its u direction around, v along the axis)."""
    u, v = mesh.uvs_t2[:, 0] / 100.0, mesh.uvs_t2[:, 1] / 100.0
    return np.c_[radius * np.sin(u / radius), v, radius * np.cos(u / radius)]


def test_rest_lengths_come_from_the_uvs():
    mesh = _sheet(4, cm=3.0)
    edges, rest = rest_edges(mesh)
    assert len(edges) == len(np.unique(np.sort(edges, 1), axis=0))  # each edge once
    assert set(np.round(rest, 6)) == {0.03, round(0.03 * np.sqrt(2), 6)}  # sides and diagonals, metres


def test_a_stretched_sheet_gets_its_lengths_back_and_an_isometric_one_stays():
    mesh = _sheet()
    relax = EdgeRelax(mesh, anchor=1e-3)
    stretched = 1.1 * mesh.verts_v3
    out = relax(stretched, 15)
    before = np.abs(stretch(stretched, relax.edges_e2, relax.rest_e) - 1)
    after = np.abs(stretch(out, relax.edges_e2, relax.rest_e) - 1)
    assert np.median(before) == pytest.approx(0.1) and np.median(after) < 0.02
    rolled = _cylinder(mesh) + np.array([0.2, 1.0, -0.1])  # bent but not stretched: nothing to do
    assert np.abs(relax(rolled, 15) - rolled).max() < 2e-3 * np.abs(stretch(rolled, relax.edges_e2, relax.rest_e)
                                                                     - 1).max() + 1e-4
    assert np.array_equal(relax(rolled, 0), rolled)


def test_rough_surface_comes_back_toward_the_smooth_one():
    mesh = _sheet(32)
    clean = _cylinder(mesh)
    rough = clean + np.random.default_rng(0).normal(scale=0.004, size=clean.shape)  # 4 mm noise, 2 cm edges
    relax = EdgeRelax(mesh, anchor=1e-3)
    out = relax(rough, 15)
    err_rough = np.linalg.norm(rough - clean, axis=1).mean()
    err_out = np.linalg.norm(out - clean, axis=1).mean()
    assert err_out < 0.8 * err_rough
    s_rough, s_out = (np.median(np.abs(stretch(x, relax.edges_e2, relax.rest_e) - 1)) for x in (rough, out))
    assert s_out < 0.3 * s_rough


def test_bad_input():
    mesh = _sheet(4)
    with pytest.raises(ValueError, match="anchor"):
        EdgeRelax(mesh, anchor=0.0)
    with pytest.raises(ValueError, match="UVs"):
        EdgeRelax(UVMesh(mesh.verts_v3, mesh.faces_f3), anchor=1e-3)
    relax = EdgeRelax(mesh, anchor=1e-3)
    with pytest.raises(ValueError, match=r"\(16, 3\)"):
        relax(mesh.verts_v3[:5], 3)
    with pytest.raises(ValueError, match="iterations"):
        relax(mesh.verts_v3, -1)
    with pytest.raises(ValueError, match="inner must be at least 1"):
        relax(mesh.verts_v3, 2, inner=0)


def test_a_call_may_take_its_own_conjugate_gradient_iterations():
    """``inner`` given to a call is the relax built with that many iterations, and fewer solve less."""
    mesh = _sheet(16)
    stretched = 1.1 * mesh.verts_v3 + np.random.default_rng(1).normal(scale=0.002, size=mesh.verts_v3.shape)
    ten = EdgeRelax(mesh, anchor=1e-3, inner=10)
    np.testing.assert_array_equal(ten(stretched, 4, inner=2), EdgeRelax(mesh, anchor=1e-3, inner=2)(stretched, 4))
    np.testing.assert_array_equal(ten(stretched, 4, inner=10), ten(stretched, 4))

    def strain(v):
        return np.median(np.abs(stretch(v, ten.edges_e2, ten.rest_e) - 1))

    assert strain(ten(stretched, 4)) < strain(ten(stretched, 4, inner=1)) < strain(stretched)

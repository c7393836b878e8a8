"""The plausibility report: each measure against a drape made to break it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from diffgi.garment.quality import CheckStopped, plausibility
from diffgi.mesh import UVMesh


def _sheet(n: int = 21, size_cm: float = 40.0, offset=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat square sheet: ``(V, 3)`` metres, ``(F, 3)``, ``(V, 2)`` pattern cm."""
    g = np.linspace(0, size_cm, n)
    uu, vv = np.meshgrid(g, g)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 1], 1), np.stack([a, a + n + 1, a + n], 1)])
    xyz = np.c_[uv / 100, np.zeros(len(uv))] + np.asarray(offset)
    return xyz, faces, uv


def _garment(*sheets) -> UVMesh:
    verts, faces, uvs, groups, off = [], [], [], [], 0
    for k, (v, f, uv) in enumerate(sheets):
        verts.append(v), faces.append(f + off), uvs.append(uv), groups.append(np.full(len(f), k))
        off += len(v)
    f = np.concatenate(faces)
    return UVMesh(np.concatenate(verts), f, np.concatenate(uvs), f.copy(), np.concatenate(groups),
                  [f"panel_{k}" for k in range(len(sheets))])


def test_an_unstretched_sheet_is_plausible():
    q = plausibility(_garment(_sheet(), _sheet(offset=(0.5, 0, 0))))
    assert q.plausible and q.area_ratio == pytest.approx({"panel_0": 1.0, "panel_1": 1.0})
    assert q.stretch["p95"] == pytest.approx(1.0) and q.sharp_folds == 0 and q.layered == 0
    assert "plausible drape" in q.lines()[0]


def test_a_crushed_panel_and_stretched_edges_are_named():
    v, f, uv = _sheet()
    q = plausibility(_garment((v * [0.8, 0.8, 1.0], f, uv), _sheet(offset=(0.5, 0, 0))))
    assert q.area_ratio["panel_0"] == pytest.approx(0.64) and not q.plausible
    assert any("'panel_0' is 0.64x" in p for p in q.problems)
    q = plausibility(_garment((v * [1.3, 1.0, 1.0], f, uv)))
    assert any("edges stretched" in p for p in q.problems)


def test_a_sheet_folded_flat_on_itself_has_sharp_folds():
    v, f, uv = _sheet(n=41)
    zig = v.copy()
    zig[:, 2] = 0.004 * ((np.arange(len(v)) % 41) % 2)  # every column of faces flips: an accordion
    zig[:, 0] = uv[:, 0] / 100 * 0.05
    q = plausibility(_garment((zig, f, uv)))
    assert q.sharp_folds > 0.3 and any("sharply folded" in p for p in q.problems)


def test_two_panels_draped_onto_each_other_are_layered():
    q = plausibility(_garment(_sheet(), _sheet(offset=(0.0, 0.0, 0.002))))
    assert q.layered > 0.5 and any("lies on another panel" in p for p in q.problems)


def test_the_layered_share_is_the_share_of_inner_vertices_with_another_panels_vertex_near():
    """Against its definition, vertex by vertex: a sheet half over another, 1.5 to 9 mm apart."""
    from scipy.spatial import cKDTree

    from diffgi.garment.quality import EDGE_BAND_CM, LAYER_MM, _layered_share

    lower = _sheet(n=41)
    v, f, uv = _sheet(n=41, offset=(0.2, 0.0, 0.0))
    v[:, 2] = 0.0015 + 0.0075 * (v[:, 1] / 0.4)  # a slope through the layer distance
    mesh = _garment(lower, (v, f, uv))
    got = _layered_share(mesh)
    owner = np.repeat([0, 1], len(lower[0]))
    tree = cKDTree(mesh.verts_v3)
    ring = np.r_[_ring(41), 41 * 41 + _ring(41)]
    near_edge = cKDTree(mesh.verts_v3[ring]).query(mesh.verts_v3, distance_upper_bound=EDGE_BAND_CM / 100)[0] < 1
    inner = np.flatnonzero(~near_edge)
    hit = [np.any(owner[tree.query_ball_point(mesh.verts_v3[i], LAYER_MM / 1000)] != owner[i]) for i in inner]
    assert 0.05 < got < 0.5 and got == pytest.approx(np.sum(hit) / len(mesh.verts_v3), abs=1e-12)


def _ring(n: int) -> np.ndarray:
    """The boundary vertices of an ``n x n`` sheet."""
    k = np.arange(n * n).reshape(n, n)
    return np.unique(np.r_[k[0], k[-1], k[:, 0], k[:, -1]])


def test_cloth_inside_the_body_is_counted():
    ball = trimesh.creation.icosphere(4, radius=0.15)
    body = UVMesh(ball.vertices, ball.faces)
    v, f, uv = _sheet()
    q = plausibility(_garment((v - [0.2, 0.2, 0.0], f, uv)), body)  # the sheet's centre passes through the ball
    assert 0.1 < q.inside_body < 0.9 and any("inside the body" in p for p in q.problems)
    assert plausibility(_garment((v + [0.0, 0.0, 0.5], f, uv)), body).inside_body == 0.0


def test_a_mesh_without_uvs_is_refused():
    v, f, _ = _sheet()
    with pytest.raises(ValueError, match="no pattern UVs"):
        plausibility(UVMesh(v, f))


def test_a_check_stops_between_its_parts_when_told():
    ball = trimesh.creation.icosphere(4, radius=0.15)
    body = UVMesh(ball.vertices, ball.faces)
    v, f, uv = _sheet()
    garment = _garment((v - [0.2, 0.2, 0.0], f, uv))
    asked = []
    whole = plausibility(garment, body, cancel=lambda: asked.append(1) and False)
    parts = len(asked)
    assert parts >= 4 and whole == plausibility(garment, body)  # asked between every part; the same report
    for stop_at in range(parts):
        calls = iter(range(parts))
        with pytest.raises(CheckStopped):
            plausibility(garment, body, cancel=lambda stop_at=stop_at, calls=calls: next(calls) == stop_at)

"""Seams: matched seam curves, the weld of a DMS mesh along them, the seam gap and the seam loss.

The test garment is the skirt template wrapped on a cylinder-like surface so
that its two side seams meet exactly, with the back panel then moved
``OFFSET`` metres down: the seam gap before the weld is that offset.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from diffgi.dms import extract
from diffgi.garment import templates
from diffgi.garment.drape_gi import drape_to_gi
from diffgi.garment.layout import flat_mesh, outline_segments
from diffgi.garment.pattern import Seam
from diffgi.mesh import UVMesh
from diffgi.seams import SeamCurve, plan_weld, seam_curves, seam_gap, seam_loss, weld, weld_by_proximity

R = 128
OFFSET = 0.003  # metres


def _wrapped(pattern, offset: float) -> UVMesh:
    """The skirt's flat mesh with panels wrapped around the body: side seams meet, the back moved down."""
    mesh = flat_mesh(pattern, max_area=20.0)
    side = pattern.panels[0].edge_points(1, 0.05)  # the front's right side: half-width x(y)
    order = np.argsort(side[:, 1])
    half = np.interp(mesh.uvs_t2[:, 1], side[order, 1], side[order, 0])
    panel = np.zeros(len(mesh.verts_v3), dtype=np.int64)
    panel[mesh.faces_f3.ravel()] = np.repeat(mesh.face_groups_f, 3)
    u = mesh.uvs_t2[:, 0] / half  # -1 .. 1 across the panel
    phi = np.where(panel == 0, np.pi / 2 - u * np.pi / 2, -np.pi / 2 - u * np.pi / 2)
    r = 2 * half / np.pi
    xyz = np.stack([r * np.cos(phi), mesh.uvs_t2[:, 1], r * np.sin(phi)], axis=1) / 100.0
    xyz[panel == 1, 1] -= offset
    return replace(mesh, verts_v3=xyz)


@pytest.fixture(scope="module")
def skirt():
    pattern = templates.sample(seed=3, family="skirt")[3]
    # the back turned a quarter in the layout, so the two sides' boundary vertices do not line up
    gi = drape_to_gi(_wrapped(pattern, OFFSET), pattern, R, 1024, rotations=np.array([0, 1]))
    return pattern, gi, extract(gi.tsdf, gi.position, gi.chart)


@pytest.fixture(scope="module")
def welded(skirt):
    pattern, gi, dms = skirt
    return weld(dms, pattern, gi.meta.layout)


def _components(mesh: UVMesh) -> int:
    f, n = mesh.faces_f3, len(mesh.verts_v3)
    graph = coo_matrix((np.ones(f.size), (np.repeat(f[:, 0], 3), f.ravel())), shape=(n, n))
    return connected_components(graph, directed=False)[0]


def _edge_counts(faces_f3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Faces per undirected edge, and per directed edge."""
    a, b = faces_f3.ravel(), np.roll(faces_f3, -1, axis=1).ravel()
    n = int(faces_f3.max()) + 1
    return np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_counts=True)[1], \
        np.unique(a * n + b, return_counts=True)[1]


def _boundary_loops(mesh: UVMesh) -> int:
    a, b = mesh.faces_f3.ravel(), np.roll(mesh.faces_f3, -1, axis=1).ravel()
    n = len(mesh.verts_v3)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    graph = coo_matrix((np.ones(int((cnt[inv] == 1).sum())), (a[cnt[inv] == 1], b[cnt[inv] == 1])), shape=(n, n))
    labels = connected_components(graph, directed=False)[1]
    return len(np.unique(labels[np.union1d(a[cnt[inv] == 1], b[cnt[inv] == 1])]))


def _uv_signed_areas(mesh: UVMesh) -> np.ndarray:
    t = mesh.uvs_t2[mesh.face_uvs_f3]
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def test_seam_curves_lie_on_the_panel_outlines(skirt):
    pattern, gi, _ = skirt
    curves = seam_curves(pattern, gi.meta.layout, R, step_px=1.0)
    assert [(c.panel_a, c.edge_a, c.panel_b, c.edge_b) for c in curves] == [("front", 1, "back", 3),
                                                                            ("front", 3, "back", 1)]
    assert all((c.chart_a, c.chart_b) == (0, 1) for c in curves)
    seg, owner = outline_segments(pattern, gi.meta.layout, R)
    for c in curves:
        assert len(c.t_n) == len(c.xy_a_n2) == len(c.xy_b_n2) > 40
        assert c.t_n[0] == 0.0 and c.t_n[-1] == 1.0
        assert np.linalg.norm(np.diff(c.xy_a_n2, axis=0), axis=1).max() <= 1.0 + 1e-9
        for xy, k in ((c.xy_a_n2, c.chart_a), (c.xy_b_n2, c.chart_b)):
            # on the zero level of the GI (TSDF in base pixels, 8 per GI pixel) and on the exact outline
            tsdf = gi.sample(xy)[1] / (1024 / R)
            assert np.abs(tsdf).max() < 1.0
            s = seg[owner == k]
            ab = s[:, 1] - s[:, 0]
            lam = np.clip(np.einsum("psk,sk->ps", xy[:, None] - s[None, :, 0], ab) / (ab**2).sum(1), 0, 1)
            d = np.linalg.norm(s[None, :, 0] + lam[..., None] * ab - xy[:, None], axis=2).min(axis=1)
            assert d.max() < 0.02
    # side A runs up the front's right edge while side B runs down the back's left edge (reverse=True)
    assert curves[0].xy_a_n2[0, 1] > curves[0].xy_a_n2[-1, 1]


def test_reverse_flips_side_b(skirt):
    pattern, gi, _ = skirt
    flipped = replace(pattern, seams=tuple(replace(s, reverse=not s.reverse) for s in pattern.seams))
    for c, f in zip(seam_curves(pattern, gi.meta.layout, R), seam_curves(flipped, gi.meta.layout, R), strict=True):
        np.testing.assert_array_equal(c.xy_a_n2, f.xy_a_n2)
        np.testing.assert_allclose(f.xy_b_n2, c.xy_b_n2[::-1], atol=1e-9)


def test_seam_gap_measures_the_built_in_offset(skirt):
    pattern, gi, dms = skirt
    gap = seam_gap(dms, pattern, gi.meta.layout)
    assert gap.shape == (2, 2)
    assert np.all(np.abs(gap[:, 0] - OFFSET) < 0.25e-3)  # mean within a quarter millimetre of 3 mm
    assert np.all(gap[:, 1] >= gap[:, 0])
    aligned = drape_to_gi(_wrapped(pattern, 0.0), pattern, R, 1024, rotations=np.array([0, 1]))
    gap0 = seam_gap(extract(aligned.tsdf, aligned.position, aligned.chart), pattern, aligned.meta.layout)
    assert np.all(gap0[:, 0] < 0.5e-3)


def test_weld_sews_the_panels_into_one_mesh(skirt, welded):
    pattern, gi, dms = skirt
    mesh, report = welded
    before = dms.to_uvmesh(gi.meta.chart_names)
    mesh.validate("welded")
    assert report.welded == (0, 1) and report.skipped == ()
    np.testing.assert_array_equal(seam_gap(mesh, pattern, gi.meta.layout, resolution=R), 0.0)
    assert _components(before) == 2 and _components(mesh) == 1
    assert _boundary_loops(before) == 2 and _boundary_loops(mesh) == 2  # waist and hem: no slits, no T-junctions
    undirected, directed = _edge_counts(mesh.faces_f3)
    assert undirected.max() == 2 and directed.max() == 1  # manifold, consistently oriented
    assert report.nonmanifold_edges == report.flipped_edges == report.collapsed_faces == 0
    assert report.inserted > 50  # the sides' vertices did not line up
    assert len(mesh.verts_v3) < len(before.verts_v3)
    assert report.verts_before == len(before.verts_v3) and report.verts_after == len(mesh.verts_v3)
    np.testing.assert_array_equal(np.c_[report.gap_before_mean_m, report.gap_before_max_m],
                                  seam_gap(dms, pattern, gi.meta.layout))
    # groups, UV areas per panel (splits keep them) and the faces' orientation in UV are kept
    assert mesh.group_names == ["front", "back"]
    for g in range(2):
        np.testing.assert_allclose(_uv_signed_areas(mesh)[mesh.face_groups_f == g].sum(),
                                   _uv_signed_areas(before)[before.face_groups_f == g].sum(), rtol=1e-9)
    assert _uv_signed_areas(mesh).min() > 0
    # a seam vertex keeps each panel's own UVs
    corners = np.stack([mesh.faces_f3.ravel(), np.repeat(mesh.face_groups_f, 3)], axis=1)
    uvs = mesh.uvs_t2[mesh.face_uvs_f3.ravel()]
    shared = np.intersect1d(corners[corners[:, 1] == 0, 0], corners[corners[:, 1] == 1, 0])
    assert len(shared) > 100
    v = shared[0]
    assert not np.allclose(uvs[(corners[:, 0] == v) & (corners[:, 1] == 0)][0],
                           uvs[(corners[:, 0] == v) & (corners[:, 1] == 1)][0])
    # vertices away from the seams keep their positions; seam vertices sit half the offset from each side
    d, _ = cKDTree(mesh.verts_v3).query(before.verts_v3[~dms.boundary_v.numpy()])
    assert d.max() == 0.0
    d, _ = cKDTree(before.verts_v3).query(mesh.verts_v3[shared])
    assert np.median(d) == pytest.approx(OFFSET / 2, abs=0.5e-3)


def test_weld_of_a_uvmesh_and_again_changes_nothing(skirt, welded):
    pattern, gi, dms = skirt
    mesh, _ = welded
    same, _ = weld(dms.to_uvmesh(gi.meta.chart_names), pattern, gi.meta.layout, resolution=R)
    np.testing.assert_allclose(same.verts_v3, mesh.verts_v3, atol=1e-6)  # UVs in float32 give the canvas points
    np.testing.assert_array_equal(same.faces_f3, mesh.faces_f3)
    again, report = weld(mesh, pattern, gi.meta.layout, resolution=R)
    assert report.inserted == report.merged == 0 and report.welded == (0, 1)
    np.testing.assert_array_equal(again.verts_v3, mesh.verts_v3)
    np.testing.assert_array_equal(again.faces_f3, mesh.faces_f3)
    np.testing.assert_array_equal(again.face_uvs_f3, mesh.face_uvs_f3)


def test_weld_joins_corners_where_four_panels_meet():
    pattern = templates.sample(seed=1, family="tee")[3]  # front, back, four half sleeves, 12 seams
    gi = drape_to_gi(flat_mesh(pattern, max_area=40.0), pattern, 64, 1024, rotations=np.array([0, 1, 2, 3, 1, 2]))
    mesh, report = weld(extract(gi.tsdf, gi.position, gi.chart), pattern, gi.meta.layout)
    assert report.welded == tuple(range(12)) and report.collapsed_faces == 0
    assert _components(mesh) == 1
    assert _boundary_loops(mesh) == 4  # neck, hem, two cuffs: the armpits close
    undirected, directed = _edge_counts(mesh.faces_f3)
    assert undirected.max() == 2 and directed.max() == 1
    np.testing.assert_array_equal(seam_gap(mesh, pattern, gi.meta.layout, resolution=64), 0.0)


def test_weld_by_proximity_merges_near_seam_vertices(skirt):
    pattern = skirt[0]
    gi = drape_to_gi(_wrapped(pattern, 0.0), pattern, R, 1024)  # mirrored panels: seam vertices line up
    dms = extract(gi.tsdf, gi.position, gi.chart)
    by_pattern, _ = weld(dms, pattern, gi.meta.layout)
    mesh, report = weld_by_proximity(dms, tolerance=0.004)
    assert _components(mesh) == 1
    assert report.merged >= 0.95 * (len(dms.verts_v3) - len(by_pattern.verts_v3))
    assert report.nonmanifold_edges == report.flipped_edges == report.collapsed_faces == 0
    assert _edge_counts(mesh.faces_f3)[0].max() == 2
    _, report0 = weld_by_proximity(dms, tolerance=0.0)
    assert report0.merged == 0


def test_seam_loss_matches_a_numpy_reference_and_has_gradients(skirt):
    pattern, gi, _ = skirt
    curves = seam_curves(pattern, gi.meta.layout, R)
    pos = torch.tensor(gi.position, dtype=torch.float64)[None].requires_grad_(True)
    loss = seam_loss(pos, curves)
    value = float(loss.detach())
    d2 = np.concatenate([np.sum((gi.sample(c.xy_a_n2)[0] - gi.sample(c.xy_b_n2)[0]) ** 2, axis=1) for c in curves])
    ref = d2.mean()  # GeometryImage.sample: an independent bilinear lookup
    assert value == pytest.approx(ref, rel=1e-6)
    assert value == pytest.approx(OFFSET**2, rel=0.5)
    loss.backward()
    g = pos.grad[0]
    assert torch.isfinite(g).all()
    # only the pixels of the bilinear footprints of the seam points get a gradient
    centres = np.stack(np.meshgrid(np.arange(R) + 0.5, np.arange(R) + 0.5), axis=-1).reshape(-1, 2)
    near = cKDTree(np.concatenate([np.concatenate([c.xy_a_n2, c.xy_b_n2]) for c in curves])).query(centres)[0]
    touched = (g.abs().sum(0) > 0).numpy().reshape(-1)
    assert near[touched].max() < np.sqrt(2) and touched.sum() > 100
    # the back panel moved up onto the front (same layout), or a small step down the gradient, lowers the loss
    aligned = drape_to_gi(_wrapped(pattern, 0.0), pattern, R, 1024, rotations=np.array([0, 1]))
    assert float(seam_loss(torch.tensor(aligned.position, dtype=torch.float64)[None], curves)) < 0.1 * value
    step = pos.detach() - 1e-4 * pos.grad / pos.grad.abs().max()
    assert float(seam_loss(step, curves)) < value


def test_seam_loss_gradcheck():
    rng = np.random.default_rng(0)
    curve = SeamCurve(0, "a", 0, 0, "b", 0, 1, np.linspace(0, 1, 5), rng.uniform(0.7, 7.3, (5, 2)),
                      rng.uniform(0.7, 7.3, (5, 2)), 8)
    pos = torch.randn(2, 3, 8, 8, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: seam_loss(p, [curve]), (pos,))
    assert float(seam_loss(pos, []).detach()) == 0.0


def test_bad_inputs_raise(skirt):
    pattern, gi, dms = skirt
    layout = gi.meta.layout
    with pytest.raises(ValueError, match="'sleeve'"):
        seam_curves(replace(pattern, seams=(Seam("front", 1, "sleeve", 3),)), layout, R)
    with pytest.raises(ValueError, match="edge 9 of panel 'back'"):
        weld(dms, replace(pattern, seams=(Seam("front", 1, "back", 9),)), layout)
    with pytest.raises(ValueError, match="chart ids"):
        weld(extract(gi.tsdf, gi.position), pattern, layout)
    with pytest.raises(ValueError, match="empty"):
        weld(extract(-np.ones((8, 8), np.float32), np.zeros((3, 8, 8), np.float32)), pattern, layout)
    with pytest.raises(ValueError, match="resolution"):
        seam_gap(dms.to_uvmesh(gi.meta.chart_names), pattern, layout)
    with pytest.raises(ValueError, match="tolerance"):
        weld_by_proximity(dms, -1.0)
    curves = seam_curves(pattern, layout, R)
    with pytest.raises(ValueError, match="resolution 128"):
        seam_loss(torch.zeros(1, 3, 64, 64), curves)
    with pytest.raises(ValueError, match=r"\(B, 3, R, R\)"):
        seam_loss(torch.zeros(3, R, R), curves)


def test_weld_plan_applies_to_new_positions(skirt):
    pattern, gi, dms = skirt
    plan = plan_weld(dms, pattern, gi.meta.layout)
    v = dms.verts_v3.double().numpy()
    assert np.abs(plan.apply(v).verts_v3 - plan.mesh.verts_v3).max() < 1e-12
    moved = v + np.random.default_rng(0).normal(scale=0.01, size=v.shape)
    again, _ = weld(replace(dms, verts_v3=torch.from_numpy(moved)), pattern, gi.meta.layout)
    assert np.abs(plan.apply(moved).verts_v3 - again.verts_v3).max() < 1e-12
    assert np.array_equal(plan.apply(moved).faces_f3, again.faces_f3)
    assert np.allclose(plan.gaps(moved), seam_gap(replace(dms, verts_v3=torch.from_numpy(moved)), pattern,
                                                  gi.meta.layout), equal_nan=True)
    with pytest.raises(ValueError, match="positions"):
        plan.apply(v[:-1])

"""Differentiable marching squares against skimage's contours, gradchecks and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.measure import find_contours

from diffgi.dms import extract, extract_batch
from diffgi.dms_tables import SADDLES, TRIANGLES


def _random_field(r=64, seed=0):
    """Noisy TSDF-like values in [-15, 15] with an outside border (closed contours)."""
    f = np.random.default_rng(seed).uniform(-15, 15, size=(r, r))
    f[0] = f[-1] = f[:, 0] = f[:, -1] = -1.0
    return f


def _shaped_field(r=64):
    """A smooth blob with a hole and a thin neck (saddles), in pixel units."""
    ii, jj = np.mgrid[:r, :r] + 0.5
    a = 22 - np.hypot(ii - 30, jj - 28)
    b = 12 - np.hypot(ii - 40, jj - 46)
    hole = np.hypot(ii - 28, jj - 26) - 5
    return np.minimum(np.maximum(a, b), hole)


def _contour_points(f):
    return np.concatenate(find_contours(f, 0, fully_connected="low"))[:, ::-1] + 0.5


def _contour_area(f):
    area = 0.0
    for c in find_contours(f, 0, fully_connected="low"):
        x, y = c[:, 1], c[:, 0]
        area += 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return area


def _uv_areas(mesh):
    t = mesh.uv_v2.detach().double().numpy()[mesh.faces_f3.numpy()]
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


FIELDS = [_random_field(), _random_field(seed=3), _shaped_field()]


@pytest.mark.parametrize("field", FIELDS, ids=["rand0", "rand3", "shape"])
@pytest.mark.parametrize(("eps", "tol"), [(1e-5, 1e-4), (0.0, 1e-9)])
def test_boundary_vertices_match_find_contours(field, eps, tol):
    pos = torch.zeros(3, *field.shape, dtype=torch.float64)
    mesh = extract(torch.tensor(field), pos, eps=eps)
    ours = mesh.xy_v2[mesh.boundary_v].detach().numpy()
    ref = np.unique(np.round(_contour_points(field), 12), axis=0)
    assert len(ours) == len(ref)
    assert cKDTree(ref).query(ours)[0].max() < tol
    assert cKDTree(ours).query(ref)[0].max() < tol


def test_eps_moves_crossings_by_at_most_eps_over_the_jump():
    f = np.random.default_rng(7).normal(size=(64, 64))  # unit-variance noise: some near-equal pairs
    f[0] = f[-1] = f[:, 0] = f[:, -1] = -1.0
    pos = torch.zeros(3, 64, 64, dtype=torch.float64)
    a = extract(torch.tensor(f), pos, eps=1e-5)
    b = extract(torch.tensor(f), pos, eps=0.0)
    moved = (a.xy_v2 - b.xy_v2).abs().sum(dim=1)[a.boundary_v].numpy()
    ends = b.xy_v2[b.boundary_v].numpy() - 0.5  # the jump |phi_a - phi_b| of each crossed edge
    lo = np.floor(ends).astype(int)
    horizontal = np.abs(ends[:, 0] - lo[:, 0]) > 0
    ja = lo[:, 0]
    ia = lo[:, 1]
    jb = np.where(horizontal, ja + 1, ja)
    ib = np.where(horizontal, ia, ia + 1)
    jump = np.abs(f[ia, ja] - f[ib, jb])
    assert (moved <= 1e-5 / jump + 1e-12).all()


@pytest.mark.parametrize("field", [_random_field(), _shaped_field()], ids=["rand", "shape"])
def test_uv_area_equals_the_area_inside_the_contours(field):
    mesh = extract(torch.tensor(field), torch.zeros(3, *field.shape, dtype=torch.float64), eps=0.0)
    areas = _uv_areas(mesh) * field.shape[0] ** 2
    assert (areas >= -1e-12).all()  # counter-clockwise in UV
    assert areas.sum() == pytest.approx(_contour_area(field), rel=1e-10)


def test_saddles_are_two_regions():
    for case in SADDLES:
        tris = [t for t in TRIANGLES[case].tolist() if t[0] >= 0]
        assert len(tris) == 2 and not set(tris[0]) & set(tris[1])
    f = -np.ones((4, 4))
    f[1, 1] = f[2, 2] = 1.0  # diagonal pair: one saddle cell between them
    mesh = extract(torch.tensor(f), torch.zeros(3, 4, 4, dtype=torch.float64))
    faces = mesh.faces_f3.numpy()
    # the two inside pixels end up in different connected components
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    n = len(mesh.verts_v3)
    assert connected_components(coo_matrix((np.ones(len(e)), e.T), shape=(n, n)), directed=False)[0] == 2


def test_vertices_are_shared_and_positions_bilinear():
    f = _shaped_field(32)
    rng = np.random.default_rng(1)
    pos = rng.normal(size=(3, 32, 32))
    mesh = extract(torch.tensor(f), torch.tensor(pos))
    # manifold inside: every interior edge is used twice
    faces = mesh.faces_f3.numpy()
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert counts.max() == 2
    # each vertex's position is the bilinear lookup of the map at its UV point
    xy = mesh.xy_v2.detach().numpy() - 0.5
    ref = np.stack([ndimage.map_coordinates(pos[c], [xy[:, 1], xy[:, 0]], order=1) for c in range(3)], 1)
    assert np.abs(mesh.verts_v3.detach().numpy() - ref).max() < 1e-9


def test_empty_field_gives_an_empty_mesh():
    mesh = extract(torch.full((16, 16), -3.0), torch.zeros(3, 16, 16))
    assert mesh.verts_v3.shape == (0, 3) and mesh.faces_f3.shape == (0, 3) and mesh.xy_v2.shape == (0, 2)
    assert mesh.to_uvmesh().faces_f3.shape == (0, 3)


def test_batch_equals_one_by_one():
    fields = [_random_field(32, s) for s in range(3)]
    rng = np.random.default_rng(2)
    pos = [rng.normal(size=(3, 32, 32)) for _ in fields]
    batch = extract_batch(torch.tensor(np.stack(fields)), torch.tensor(np.stack(pos)))
    for f, p, m in zip(fields, pos, batch, strict=True):
        one = extract(torch.tensor(f), torch.tensor(p))
        assert torch.equal(one.faces_f3, m.faces_f3)
        assert torch.allclose(one.verts_v3, m.verts_v3) and torch.allclose(one.xy_v2, m.xy_v2)


def test_chart_ids_and_obj_groups():
    f = -np.ones((16, 16))
    f[2:7, 2:7] = 2.0
    f[9:14, 9:14] = 2.0
    chart = np.full((16, 16), -1)
    chart[2:7, 2:7] = 0
    chart[9:14, 9:14] = 1
    mesh = extract(torch.tensor(f), torch.zeros(3, 16, 16, dtype=torch.float64), torch.tensor(chart))
    assert set(mesh.chart_v.tolist()) == {0, 1}
    uv = mesh.to_uvmesh(["front", "back"])
    assert uv.group_names == ["front", "back"] and set(uv.face_groups_f.tolist()) == {0, 1}


def _grad_inputs(field, seed=0):
    t = torch.tensor(field, dtype=torch.float64, requires_grad=True)
    p = torch.tensor(np.random.default_rng(seed).normal(size=(3, *field.shape)), requires_grad=True)
    return t, p


def _fn(eps):
    def f(t, p):
        m = extract(t, p, eps=eps)
        return m.verts_v3, m.xy_v2
    return f


@pytest.mark.parametrize("eps", [1e-5, 0.0])
def test_gradcheck_on_a_shaped_field(eps):
    t, p = _grad_inputs(_shaped_field(12) * 0.37)
    assert torch.autograd.gradcheck(_fn(eps), (t, p), eps=1e-7, atol=1e-6)


def test_gradcheck_near_equal_corners_plateaus_and_saddles():
    f = np.full((8, 8), -15.0)  # a plateau of the truncated TSDF
    f[2:6, 2:6] = 15.0  # an inside plateau: equal neighbours everywhere
    f[3, 6] = 1e-4  # near-equal corners across the zero level: the eps path
    f[3, 7] = -1e-4
    f[6, 1], f[7, 2], f[6, 2], f[7, 1] = 2.0, 3.0, -2.5, -1.5  # a saddle cell
    t, p = _grad_inputs(f)
    assert torch.autograd.gradcheck(_fn(1e-5), (t, p), eps=1e-9, atol=1e-4, rtol=1e-3)
    m = extract(t, p)
    (m.verts_v3.square().sum() + m.xy_v2.square().sum()).backward()
    assert torch.isfinite(t.grad).all() and torch.isfinite(p.grad).all()
    assert t.grad.abs().sum() > 0 and p.grad.abs().sum() > 0


def test_gradient_moves_the_boundary_the_right_way():
    f = -np.ones((8, 8))
    f[2:6, 2:6] = 1.0
    t, p = _grad_inputs(f)
    m = extract(t, p)
    right_edge = (m.xy_v2[:, 0] > 5.9) & m.boundary_v
    m.xy_v2[right_edge, 0].sum().backward()
    # raising the inside value on the right column moves its crossings outwards (+x)
    assert (t.grad[2:6, 5] > 0).all() and (t.grad[2:6, 6] > 0).all()


@pytest.mark.parametrize(
    ("tsdf", "pos", "msg"),
    [
        (torch.full((8, 8), float("nan")), torch.zeros(3, 8, 8), "NaN"),
        (torch.zeros(8, 8), torch.full((3, 8, 8), float("inf")), "NaN or infinite"),
        (torch.zeros(8, 8), torch.zeros(3, 8, 9), "position must have shape"),
        (torch.zeros(8, 9), torch.zeros(3, 8, 9), "tsdf must have shape"),
        (torch.zeros(8, 8, dtype=torch.int32), torch.zeros(3, 8, 8), "floating point"),
        (torch.zeros(8), torch.zeros(3, 8, 8), "expected tsdf"),
    ],
)
def test_bad_input(tsdf, pos, msg):
    with pytest.raises(ValueError, match=msg):
        extract(tsdf, pos)


@pytest.mark.parametrize("field", FIELDS, ids=["rand0", "rand3", "shape"])
def test_vertices_are_a_fixed_blend_of_the_position_map(field):
    rng = np.random.default_rng(1)
    r = field.shape[0]
    pos = rng.normal(size=(3, r, r))
    mesh = extract(torch.from_numpy(field), torch.from_numpy(pos))
    blend = mesh.position_blend()
    assert blend.shape == (len(mesh.verts_v3), r * r)
    assert np.abs(blend @ pos.reshape(3, -1).T - mesh.verts_v3.numpy()).max() < 1e-12
    other = rng.normal(size=(3, r, r))  # new positions, same TSDF: the same blend
    again = extract(torch.from_numpy(field), torch.from_numpy(other))
    assert np.abs(blend @ other.reshape(3, -1).T - again.verts_v3.numpy()).max() < 1e-12
    assert np.allclose(np.asarray(blend.sum(axis=1)).ravel(), 1.0)

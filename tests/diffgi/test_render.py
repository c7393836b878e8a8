"""Normal-map rendering: analytic sphere, camera behaviour, occlusion, gradients, NC."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from diffgi import render
from diffgi.render import VIEWS, normal_consistency, render_normals


def _sphere(radius=0.8, centre=(0.0, 0.0, 0.0)):
    s = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    return torch.tensor(s.vertices + np.asarray(centre), dtype=torch.float64), torch.tensor(s.faces)


def test_unit_sphere_normals_match_the_analytic_ones():
    v, f = _sphere(1.0 * 0.8)
    maps = render_normals(v, f, size=128).numpy()
    ii, jj = np.mgrid[:128, :128]
    x, y = (jj + 0.5) / 64 - 1, 1 - (ii + 0.5) / 64
    r2 = x * x + y * y
    for k, view in enumerate(VIEWS):
        m = maps[k]
        seen = (r2 < 0.8**2 * 0.98) & (np.abs(m).sum(-1) > 0)
        assert seen.sum() > 0.9 * np.pi * (0.8 * 64) ** 2 * 0.98
        depth = np.sqrt(np.clip(0.64 - r2, 0, None))
        # in every view the visible hemisphere faces its camera: (image x, image y, towards camera)
        ax, ay, az = (np.array(a, float) for a in {
            "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)), "back": ((-1, 0, 0), (0, 1, 0), (0, 0, -1)),
            "left": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)), "right": ((0, 0, -1), (0, 1, 0), (1, 0, 0))}[view])
        truth = (x[..., None] * ax + y[..., None] * ay + depth[..., None] * az) / 0.8
        assert np.abs(m[seen] - truth[seen]).mean() < 0.02


def test_moving_towards_the_camera_changes_only_what_occlusion_says():
    v, f = _sphere(0.3, (0.2, 0.0, 0.0))
    w, g = _sphere(0.3, (-0.1, 0.0, -0.2))
    both = torch.cat([v, w]), torch.cat([f, g + len(v)])
    base = render_normals(*both, size=96, views=("front",))
    # moving everything towards the front camera changes nothing in an orthographic view
    shifted = render_normals(both[0] + torch.tensor([0.0, 0.0, 0.3], dtype=torch.float64), both[1], size=96,
                             views=("front",))
    assert torch.allclose(base, shifted, atol=1e-9)
    # bringing the back sphere in front of the other makes it the one seen where they overlap
    w2 = w + torch.tensor([0.0, 0.0, 0.6], dtype=torch.float64)
    swapped = render_normals(torch.cat([v, w2]), both[1], size=96, views=("front",))
    only_w = render_normals(w2, g, size=96, views=("front",))
    seen_w = only_w.abs().sum(-1) > 0
    assert torch.allclose(swapped[seen_w], only_w[seen_w], atol=1e-9)
    assert not torch.allclose(base[seen_w], only_w[seen_w])
    # and a sideways move of 0.25 (12 pixels at 96 px over 2 units) moves the picture
    side = render_normals(both[0] + torch.tensor([0.25, 0.0, 0.0], dtype=torch.float64), both[1], size=96,
                          views=("front",))
    assert torch.allclose(side[0, :, 12:], base[0, :, :-12], atol=0.05)


def test_gradients_reach_vertices_and_are_finite():
    v, f = _sphere(0.7)
    v = v.clone().requires_grad_()
    target = render_normals(v.detach() * torch.tensor([1.0, 0.8, 1.0], dtype=torch.float64), f, size=64)
    loss = (render_normals(v, f, size=64) - target).abs().mean()
    loss.backward()
    assert torch.isfinite(v.grad).all() and v.grad.abs().sum() > 0


def test_gradcheck_on_a_small_mesh():
    v = torch.tensor([[-0.5, -0.5, 0.0], [0.5, -0.4, 0.1], [0.4, 0.5, -0.1], [-0.5, 0.45, 0.05]],
                     dtype=torch.float64, requires_grad=True)
    f = torch.tensor([[0, 1, 2], [0, 2, 3]])
    assert torch.autograd.gradcheck(lambda x: render_normals(x, f, size=16, views=("front",)), (v,), atol=1e-6)


def test_normal_consistency():
    v, f = _sphere(0.7)
    a = render_normals(v, f, size=64)
    assert normal_consistency(a, a) == 1.0
    b = render_normals(v * torch.tensor([1.0, 1.0, 0.5], dtype=torch.float64), f, size=64)
    assert 0.5 < normal_consistency(a, b) < 0.99


def test_bad_input():
    v, f = _sphere(0.5)
    with pytest.raises(ValueError, match="unknown view"):
        render_normals(v, f, views=("top",))
    with pytest.raises(ValueError, match="NaN"):
        render_normals(torch.full_like(v, float("nan")), f)
    with pytest.raises(ValueError, match="float"):
        render_normals(v.long(), f)


@pytest.mark.skipif(not render.nvdiffrast_available(), reason="nvdiffrast and CUDA are not both present")
def test_nvdiffrast_matches_the_torch_rasteriser():
    verts, faces = _sphere()
    v, f = verts.float().cuda(), faces.cuda()
    a = render.render_normals(v, f, 128, backend="torch").cpu()
    b = render.render_normals(v, f, 128, backend="nvdiffrast").cpu()
    seen_a, seen_b = a.abs().sum(-1) > 0, b.abs().sum(-1) > 0
    assert (seen_a != seen_b).float().mean() < 0.01  # coverage differs only on edge pixels
    both = seen_a & seen_b
    assert (a[both] - b[both]).abs().mean() < 0.01


def test_backend_errors():
    v, f = _sphere()
    with pytest.raises(ValueError, match="unknown backend"):
        render.render_normals(v, f, 16, backend="opengl")
    if not render.nvdiffrast_available():
        with pytest.raises(ValueError, match="needs CUDA and the nvdiffrast package"):
            render.render_normals(v, f, 16, backend="nvdiffrast")

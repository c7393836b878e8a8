"""The occupancy baseline tessellation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from diffgi.tessellate import tessellate


def test_full_and_three_pixel_blocks():
    valid = torch.zeros(4, 4, dtype=torch.bool)
    valid[0, 0] = valid[0, 1] = valid[1, 0] = valid[1, 1] = True  # a full block: 2 triangles
    valid[2, 3] = valid[3, 3] = valid[3, 2] = True  # three of a block: 1 triangle
    pos = torch.arange(48, dtype=torch.float64).reshape(3, 4, 4)
    m = tessellate(valid, pos)
    assert m.faces_f3.shape == (3, 3) and m.verts_v3.shape == (7, 3)
    t = m.uv_v2.numpy()[m.faces_f3.numpy()]
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert (area > 0).all()  # counter-clockwise in UV
    assert torch.equal(m.verts_v3[0], pos[:, 0, 0])


def test_area_of_a_rectangle_and_its_boundary():
    valid = torch.zeros(16, 16, dtype=torch.bool)
    valid[3:9, 2:12] = True  # 6 x 10 pixel centres -> a 5 x 9 rectangle of cells
    m = tessellate(valid, torch.zeros(3, 16, 16))
    assert len(m.faces_f3) == 2 * 5 * 9
    assert int(m.boundary_v.sum()) == 2 * (6 + 10) - 4


def test_gradients_reach_positions():
    valid = torch.ones(5, 5, dtype=torch.bool)
    pos = torch.randn(3, 5, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: tessellate(valid, p).verts_v3, (pos,))


def test_empty_and_bad_input():
    m = tessellate(torch.zeros(8, 8, dtype=torch.bool), torch.zeros(3, 8, 8))
    assert m.faces_f3.shape == (0, 3) and m.verts_v3.shape == (0, 3)
    with pytest.raises(ValueError, match="bool"):
        tessellate(torch.zeros(8, 8), torch.zeros(3, 8, 8))
    with pytest.raises(ValueError, match="position must be"):
        tessellate(torch.zeros(8, 8, dtype=torch.bool), torch.zeros(3, 8, 7))
    with pytest.raises(ValueError, match="NaN"):
        tessellate(torch.ones(8, 8, dtype=torch.bool), torch.full((3, 8, 8), np.nan))


def test_boundary_flags_match_edges_used_once():
    rng = np.random.default_rng(0)
    valid = torch.from_numpy(rng.random((24, 24)) > 0.25)
    m = tessellate(valid, torch.zeros(3, 24, 24))
    f = m.faces_f3.numpy()
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    on_open_edge = np.zeros(len(m.verts_v3), bool)
    on_open_edge[uniq[counts == 1].ravel()] = True
    used = np.zeros(len(m.verts_v3), bool)
    used[f.ravel()] = True
    flags = m.boundary_v.numpy()
    assert (flags[used] == on_open_edge[used]).all()

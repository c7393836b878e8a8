"""Chart extraction and AABB packing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from diffgi.charts import ChartPlacement, Layout, layout_mesh_charts, mesh_charts, pack_charts
from diffgi.mesh import UVMesh
from diffgi.shapes import merge_panels, triangulate_outline


def _square_panel(name, size, origin=(0.0, 0.0)):
    uv, f = triangulate_outline(np.array([[0, 0], [size, 0], [size, size], [0, size]], float) + origin)
    return (name, uv, np.c_[uv, np.zeros(len(uv))], f)


def test_groups_become_charts(skirt):
    mesh, face_chart, names = mesh_charts(skirt, "groups")
    assert names == ["front", "back"]
    assert (face_chart == skirt.face_groups_f).all()


def test_islands_split_a_single_group():
    mesh = merge_panels([_square_panel("a", 1.0), _square_panel("b", 1.0, (3, 0))])
    one_group = UVMesh(mesh.verts_v3, mesh.faces_f3, mesh.uvs_t2, mesh.face_uvs_f3)
    _, face_chart, names = mesh_charts(one_group, "auto")
    assert len(names) == 2
    assert set(face_chart[: len(face_chart) // 2]) != set(face_chart[len(face_chart) // 2 :])


def test_xatlas_when_the_mesh_has_no_uvs():
    import trimesh

    box = trimesh.creation.box()
    mesh = UVMesh(box.vertices, box.faces)
    out, face_chart, names = mesh_charts(mesh, "auto")
    assert out.has_uvs and len(names) >= 1
    assert (out.verts_v3[out.faces_f3] == box.vertices[box.faces]).all()


def test_zero_area_chart_is_rejected():
    name, uv, xyz, f = _square_panel("flat", 1.0)
    uv = uv.copy()
    uv[:, 1] = 0.0  # every triangle collapses to a line in UV
    mesh = merge_panels([_square_panel("ok", 1.0), (name, uv, xyz, f)])
    m, fc, names = mesh_charts(mesh, "groups")
    with pytest.raises(ValueError, match="chart 'flat' has zero UV area"):
        layout_mesh_charts(m, fc, names, 256, 4)


def test_unknown_mode_and_missing_uvs():
    mesh = UVMesh(np.eye(3), [[0, 1, 2]])
    with pytest.raises(ValueError, match="unknown chart mode"):
        mesh_charts(mesh, "magic")
    with pytest.raises(ValueError, match="no UVs"):
        mesh_charts(mesh, "groups")


def _boxes(layout: Layout):
    out = []
    for c in layout.charts:
        w = (c.uv_max[0] - c.uv_min[0]) * layout.px_per_uv
        h = (c.uv_max[1] - c.uv_min[1]) * layout.px_per_uv
        if c.rotation % 2:
            w, h = h, w
        out.append((c.offset[0], c.offset[1], w, h))
    return np.array(out)


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.tuples(st.floats(0.1, 50), st.floats(0.1, 50)), min_size=1, max_size=12),
    padding=st.floats(0, 20),
)
def test_packing_is_inside_and_apart(sizes, padding):
    wh = np.array(sizes)
    names = [f"c{k}" for k in range(len(wh))]
    layout = pack_charts(np.zeros_like(wh), wh, wh.prod(axis=1), names, 512, padding)
    b = _boxes(layout)
    assert (b[:, 0] >= padding / 2 - 1e-6).all() and (b[:, 1] >= padding / 2 - 1e-6).all()
    assert (b[:, 0] + b[:, 2] <= 512 - padding / 2 + 1e-6).all()
    assert (b[:, 1] + b[:, 3] <= 512 - padding / 2 + 1e-6).all()
    for i in range(len(b)):
        for j in range(i + 1, len(b)):
            gap_x = max(b[j, 0] - (b[i, 0] + b[i, 2]), b[i, 0] - (b[j, 0] + b[j, 2]))
            gap_y = max(b[j, 1] - (b[i, 1] + b[i, 3]), b[i, 1] - (b[j, 1] + b[j, 3]))
            assert max(gap_x, gap_y) >= padding - 1e-6
    assert 0 < layout.fill_ratio <= 1 + 1e-9


def test_packing_fills_the_canvas_for_equal_squares():
    wh = np.ones((4, 2))
    layout = pack_charts(np.zeros_like(wh), wh, np.ones(4), list("abcd"), 256, 0.0)
    assert layout.fill_ratio == pytest.approx(1.0, rel=1e-5)


def test_uv_to_canvas_flips_v_and_rotates():
    c = ChartPlacement("a", (0.0, 0.0), (2.0, 1.0), 0, (10.0, 20.0))
    layout = Layout(64, 3.0, 0.0, (c,), 0.1)
    xy = layout.uv_to_canvas(np.array([[0.0, 1.0], [2.0, 0.0]]), np.array([0, 0]))
    assert np.allclose(xy, [[10, 20], [16, 23]])  # top-left stays top-left, v points up
    rot = Layout(64, 3.0, 0.0, (ChartPlacement("a", (0.0, 0.0), (2.0, 1.0), 1, (0.0, 0.0)),), 0.1)
    xy = rot.uv_to_canvas(np.array([[0.0, 1.0], [2.0, 1.0], [2.0, 0.0]]), np.zeros(3, int))
    assert np.allclose(xy, [[3, 0], [3, 6], [0, 6]])  # a quarter turn: the 6x3 box becomes 3x6


def test_layout_keeps_one_scale_for_all_charts(skirt):
    mesh, fc, names = mesh_charts(skirt)
    layout = layout_mesh_charts(mesh, fc, names, 1024, 16)
    uv = mesh.uvs_t2[mesh.face_uvs_f3]
    for c in range(len(names)):
        pts = uv[fc == c].reshape(-1, 2)
        xy = layout.uv_to_canvas(pts, np.full(len(pts), c))
        assert np.allclose(np.ptp(xy, axis=0), np.ptp(pts, axis=0) * layout.px_per_uv)

"""The mesh plan of a drape: a fixed sparse blend of the position map, with panel fragments dropped."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from diffgi.garment import templates
from diffgi.garment.drape_gi import drape_to_gi
from diffgi.garment.layout import flat_mesh
from diffgi.mesh import UVMesh
from diffgi.mesh_plan import drop_fragments, mesh_plan


def _grid(n: int, x0: float, group: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An ``n`` x ``n`` quad grid (2 n^2 faces) at ``x0``, all of one group."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    verts = np.c_[i.ravel() + x0, j.ravel(), np.zeros(i.size)].astype(np.float64)
    v = (i[:-1, :-1] * (n + 1) + j[:-1, :-1]).ravel()
    faces = np.concatenate([np.c_[v, v + n + 1, v + 1], np.c_[v + 1, v + n + 1, v + n + 2]])
    return verts, faces, np.full(len(faces), group)


def _merge(*parts) -> UVMesh:
    verts, faces, groups, off = [], [], [], 0
    for v, f, g in parts:
        verts.append(v), faces.append(f + off), groups.append(g)
        off += len(v)
    v = np.concatenate(verts)
    return UVMesh(v, np.concatenate(faces), uvs_t2=v[:, :2].copy(), face_groups_f=np.concatenate(groups),
                  group_names=["front", "sleeve"])


def test_a_small_piece_of_a_panel_is_dropped_and_the_vertices_follow():
    main, island = _grid(10, 0.0, 0), _grid(1, 50.0, 0)  # 200 faces and a 2-face island of the same panel
    sleeve = _grid(6, 20.0, 1)  # another panel, unsewn: its own piece, kept
    mesh = _merge(main, island, sleeve)
    out, kept = drop_fragments(mesh)
    assert len(out.faces_f3) == len(mesh.faces_f3) - 2
    np.testing.assert_array_equal(out.verts_v3, mesh.verts_v3[kept])
    assert out.verts_v3[:, 0].max() < 50.0  # the island's vertices are gone
    # faces and UVs still name the same points
    np.testing.assert_array_equal(out.verts_v3[out.faces_f3], mesh.verts_v3[mesh.faces_f3][mesh.verts_v3[
        mesh.faces_f3][:, :, 0].max(axis=1) < 50.0])
    np.testing.assert_array_equal(out.uvs_t2[out.face_uvs_f3][:, :, :2], out.verts_v3[out.faces_f3][:, :, :2])
    assert out.face_groups_f.tolist().count(1) == 72
    same, all_kept = drop_fragments(_merge(main, sleeve))  # nothing to drop: the mesh itself
    assert len(same.faces_f3) == 272 and np.array_equal(all_kept, np.arange(len(same.verts_v3)))


def test_a_piece_of_several_panels_or_a_large_one_stays():
    main, half = _grid(10, 0.0, 0), _grid(4, 50.0, 0)  # 32 faces: 16% of the panel, a piece in its own right
    out, _ = drop_fragments(_merge(main, half))
    assert len(out.faces_f3) == 232
    out, _ = drop_fragments(_merge(main, half), share=0.2)
    assert len(out.faces_f3) == 200


def test_the_plan_drops_an_island_cut_off_a_panel():
    pattern = templates.sample(seed=1, family="skirt")[3]
    gi = drape_to_gi(flat_mesh(pattern, max_area=20.0), pattern, 64, 1024)
    clean = mesh_plan(pattern, gi.meta.layout, gi, weld=True)
    # a 2x2-pixel island of panel 0 in the canvas' empty corner
    free = np.argwhere(gi.tsdf[:8, :8] < -0.9 * gi.meta.truncation)
    assert len(free) > 20
    tsdf, chart = gi.tsdf.copy(), gi.chart.copy()
    tsdf[2:4, 2:4], chart[2:4, 2:4] = 0.5 * gi.meta.truncation, 0
    tsdf[1:5, 1:5] = np.where(tsdf[1:5, 1:5] > 0, tsdf[1:5, 1:5], -0.1)
    spotted = replace(gi, tsdf=tsdf, chart=chart)
    import torch

    from diffgi.dms import extract

    def faces(g):
        return len(extract(torch.from_numpy(g.tsdf), torch.from_numpy(g.position), torch.from_numpy(g.chart)).faces_f3)

    assert faces(spotted) > faces(gi)  # DMS extracts the island
    plan = mesh_plan(pattern, gi.meta.layout, spotted, weld=True)
    assert len(plan.mesh.faces_f3) == len(clean.mesh.faces_f3)
    assert plan.blend.shape == (len(plan.mesh.verts_v3), 64 * 64)
    flat = spotted.position.reshape(3, -1).T
    np.testing.assert_allclose(plan.blend @ flat, clean.blend @ gi.position.reshape(3, -1).T, atol=1e-9)

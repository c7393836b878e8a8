"""Refine a learned drape with physics: the cloth engine warm-started from the learned garment.

The learned drape (:class:`~diffgi.pipeline.DrapePipeline`) gives a mesh whose
UVs are pattern centimetres per panel. :func:`warm_start` puts every vertex of
the cloth engine's mesh of the same pattern (:func:`~diffgi.garment.drape.cloth_mesh`)
where the learned garment has that pattern point (barycentric lookup in the
panel's UV triangles; the nearest UV vertex for points just outside them), and
:func:`refine` runs :func:`~diffgi.garment.drape.drape` from there with a short
schedule: the seams are already closed, so the sewing phase is brief.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from diffgi.garment.drape import DrapeResult, DrapeSettings, cloth_mesh, drape
from diffgi.garment.pattern import Pattern
from diffgi.mesh import UVMesh

REFINE_SETTINGS = DrapeSettings(sew_frames=10, ramp_frames=10, settle_frames=120)


def warm_start(pattern: Pattern, learned: UVMesh, settings: DrapeSettings = REFINE_SETTINGS) -> np.ndarray:
    """``(V, 3)`` positions (metres) of the cloth mesh's vertices taken from a learned drape.

    Raises:
        ValueError: the learned mesh has no UVs, or lacks a panel of the pattern.
    """
    from scipy.spatial import cKDTree

    if not learned.has_uvs:
        raise ValueError("the learned drape has no UVs (pattern centimetres) to match the pattern with")
    cm = cloth_mesh(pattern, settings)
    out = np.empty_like(cm.xyz_v3)
    for k, name in enumerate(pattern.panel_names):
        if name not in learned.group_names:
            raise ValueError(f"the learned drape has no panel '{name}'")
        faces = np.flatnonzero(learned.face_groups_f == learned.group_names.index(name))
        tri_uv = learned.uvs_t2[learned.face_uvs_f3[faces]]  # (F, 3, 2)
        tri_xyz = learned.verts_v3[learned.faces_f3[faces]]  # (F, 3, 3)
        want = np.flatnonzero(cm.panel_v == k)
        q = cm.uv_v2[want]  # (Q, 2)
        centres = tri_uv.mean(axis=1)
        _, near = cKDTree(centres).query(q, k=min(8, len(faces)))
        near = near.reshape(len(q), -1)
        best_w = np.full((len(q), 3), np.nan)
        best_f = np.zeros(len(q), dtype=np.int64)
        for j in range(near.shape[1]):
            f = near[:, j]
            a, b, c = tri_uv[f, 0], tri_uv[f, 1], tri_uv[f, 2]
            v0, v1, v2 = b - a, c - a, q - a
            den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
            ok_den = np.abs(den) > 1e-12
            wb = np.where(ok_den, (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / np.where(ok_den, den, 1), -1)
            wc = np.where(ok_den, (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / np.where(ok_den, den, 1), -1)
            w = np.stack([1 - wb - wc, wb, wc], axis=1)
            inside = (w >= -1e-6).all(axis=1) & np.isnan(best_w[:, 0])
            best_w[inside], best_f[inside] = w[inside], f[inside]
        found = ~np.isnan(best_w[:, 0])
        pos = np.einsum("qk,qkd->qd", np.nan_to_num(best_w[found]), tri_xyz[best_f[found]])
        out[want[found]] = pos
        if (~found).any():  # outline points a hair outside the learned triangles: the nearest UV vertex
            corner_uv = tri_uv.reshape(-1, 2)
            _, idx = cKDTree(corner_uv).query(q[~found])
            out[want[~found]] = tri_xyz.reshape(-1, 3)[idx]
    return out


def refine(pattern: Pattern, body: UVMesh, learned: UVMesh, settings: DrapeSettings = REFINE_SETTINGS,
           progress: Callable[[float], bool | None] | None = None) -> DrapeResult:
    """Drape ``pattern`` on ``body`` with the cloth engine, starting from the learned garment.

    ``progress`` is called with the fraction done each frame; returning ``False`` cancels (a
    :class:`~diffgi.garment.drape.DrapeError`).

    Raises:
        DrapeError: the simulation blew up, the garment fell off, or it was cancelled.
        ValueError: a learned drape that does not belong to the pattern.
    """
    start = warm_start(pattern, learned, settings)
    return drape(pattern, body, replace(settings), progress=progress, start_v3=start)

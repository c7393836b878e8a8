"""The mesh plan of a drape: for a fixed pattern TSDF, the garment mesh is a fixed sparse blend of the
position map's pixels.

DMS topology and the seam weld depend only on the TSDF and the chart map, which
a :class:`~diffgi.pipeline.DrapePipeline` takes from the pattern. So they are
planned once per pattern (:func:`mesh_plan`); every drape of that pattern then
costs two sparse products (:class:`MeshPlan`).

Near an acute corner of a small panel the zero level of the TSDF can cut a corner's tip off as an island of a
few triangles; sewn to nothing, it floats wherever the decoder puts those pixels (a dress sleeve's hem corner
hung 14 cm below its seam). :func:`drop_fragments` removes such pieces from the plan.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from diffgi.charts import Layout
from diffgi.dms import extract
from diffgi.geometry_image import GeometryImage
from diffgi.mesh import UVMesh


@dataclass(frozen=True)
class MeshPlan:
    """What turns a geometry image of a fixed TSDF into the garment mesh: sparse blends of its pixels.

    ``blend`` ``(V, R R)`` gives the (welded) vertices from the flat position map,
    ``mesh`` the faces, pattern-cm UVs and groups; ``dms_blend`` and ``weld``
    give the seam gaps before welding.
    """

    blend: object
    mesh: UVMesh
    dms_blend: object
    weld: object


def mesh_plan(pattern, layout: Layout, gi: GeometryImage, weld: bool) -> MeshPlan:
    """Plan the mesh of ``pattern`` in ``layout`` from a geometry image with the pattern's TSDF (and weld it).

    Raises:
        ValueError: a TSDF with no surface.
    """
    dms = extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position), torch.from_numpy(gi.chart))
    if len(dms.faces_f3) == 0:
        raise ValueError("the drape has no surface; the pattern's panels are too small for the canvas")
    resolution = gi.resolution
    dms_blend = dms.position_blend()
    if weld and pattern.seams:
        from diffgi import seams

        plan = seams.plan_weld(dms, pattern, layout, resolution)
        mesh, blend = plan.mesh, (plan.weights @ dms_blend).tocsr()
    else:
        plan, mesh, blend = None, dms.to_uvmesh(pattern.panel_names), dms_blend
    mesh, kept = drop_fragments(mesh)
    return MeshPlan(blend[kept], pattern_uvs(mesh, layout, resolution, pattern.panel_names), dms_blend, plan)


FRAGMENT_SHARE = 0.05  # a piece of one panel this small next to the panel's faces is a fragment


def drop_fragments(mesh: UVMesh, share: float = FRAGMENT_SHARE) -> tuple[UVMesh, np.ndarray]:
    """The mesh without panel fragments, and the indices ``(V',)`` of the vertices kept.

    A fragment is a connected piece made of one panel's faces only, with at most ``share`` of that panel's
    faces: the panel's cloth is elsewhere. Pieces of several panels (a sewn garment) and a panel's main piece
    (an unsewn panel, each garment of an outfit) stay.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f, n = mesh.faces_f3, len(mesh.verts_v3)
    if len(f) == 0:
        return mesh, np.arange(n)
    graph = coo_matrix((np.ones(f.size), (np.repeat(f[:, 0], 3), f.ravel())), shape=(n, n))
    label = connected_components(graph, directed=False)[1][f[:, 0]]  # (F,) piece of each face
    groups = mesh.face_groups_f
    lo, hi = np.full(n, groups.max()), np.zeros(n, dtype=groups.dtype)  # per piece, its lowest and highest group
    np.minimum.at(lo, label, groups)
    np.maximum.at(hi, label, groups)
    small = np.bincount(label, minlength=n) <= share * np.bincount(groups)[lo]
    drop = ((lo == hi) & small)[label]
    if not drop.any():
        return mesh, np.arange(n)
    faces = f[~drop]
    kept = np.unique(faces)
    index = np.full(n, -1, dtype=np.int64)
    index[kept] = np.arange(len(kept))
    uv_faces = None if mesh.face_uvs_f3 is None else mesh.face_uvs_f3[~drop]
    lines = None
    if mesh.lines_e2 is not None:
        lines = index[mesh.lines_e2]
        lines = lines[(lines >= 0).all(axis=1)]
    return replace(mesh, verts_v3=mesh.verts_v3[kept], faces_f3=index[faces], face_uvs_f3=uv_faces,
                   face_groups_f=groups[~drop], lines_e2=lines), kept


def nearest_chart(chart_rr: np.ndarray, tsdf_rr: np.ndarray) -> np.ndarray:
    """Chart ids for a decoded TSDF: the nearest panel of the pattern's own map."""
    from scipy import ndimage

    known = chart_rr >= 0
    _, (qi, qj) = ndimage.distance_transform_edt(~known, return_indices=True)
    return np.where(tsdf_rr > 0, chart_rr[qi, qj], -1).astype(np.int32)


def pattern_uvs(mesh: UVMesh, layout: Layout, resolution: int, panel_names: list[str]) -> UVMesh:
    """The mesh with its canvas UVs turned into pattern centimetres (each panel's flat coordinates)."""
    aff = layout.chart_affines()  # (C, 2, 3): pattern cm -> canvas base px
    factor = layout.resolution / resolution
    uv = np.asarray(mesh.uvs_t2, dtype=np.float64)
    xy = np.stack([uv[:, 0] * resolution, (1.0 - uv[:, 1]) * resolution], 1) * factor  # base px
    chart_of_group = np.array([panel_names.index(g) if g in panel_names else -1 for g in mesh.group_names])
    corner_chart = np.repeat(chart_of_group[mesh.face_groups_f], 3)
    uv_chart = np.full(len(uv), -1)
    uv_chart[np.asarray(mesh.face_uvs_f3).reshape(-1)] = corner_chart
    out = uv.copy()
    for k in range(len(aff)):
        sel = uv_chart == k
        if sel.any():
            a, b = aff[k, :, :2], aff[k, :, 2]
            out[sel] = (xy[sel] - b) @ np.linalg.inv(a).T
    return replace(mesh, uvs_t2=out)

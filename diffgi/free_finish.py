"""The finish of a garment generated without a pattern: its geometry image's own texel density as its rest shape.

A decoded geometry image is rough at the scale of its pixels (the VAE's reconstructions of the design-space test
garments: 9.6% of the interior edges of their DMS meshes folded past 90 degrees, against 0.06% for the garments'
own geometry images). A drape smooths and relaxes its mesh toward the pattern's edge lengths
(:class:`~diffgi.finish.Finish`); a garment from a label or an image has no pattern, but its geometry image has what
makes one: every chart is laid out at one global scale, so each mesh edge's length on the canvas, times that scale,
is its length in the cloth. :func:`texel_scale` measures the scale on the smoothed surface (the median ratio of 3D
to canvas edge lengths), and :func:`finish_free` runs Taubin smoothing and the isometric relax
(:class:`~diffgi.relax.EdgeRelax`) with those rest lengths. On the VAE's reconstructions of every third test garment
(20 smoothing iterations, 40 relax steps) the folded edges fell from 9.6% to 0.7%, the spread of face areas (95th
over 50th percentile) from 4.5 to 1.1 (1.07 for the ground truth), and the Chamfer distance to the ground truth
from 4.15e-3 to 2.63e-3.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from diffgi.mesh import UVMesh


def texel_scale(mesh: UVMesh) -> float:
    """Metres per UV unit of a mesh whose UVs are its geometry-image canvas (``u = x / R``): the median over edges of
    3D length over UV length.

    Raises:
        ValueError: a mesh without UVs, faces or edges of any UV length.
    """
    from diffgi.relax import rest_edges

    edges, uv_length = rest_edges(mesh, 1.0)
    keep = uv_length > 0
    if not keep.any():
        raise ValueError("the mesh has no edges of any length on its canvas")
    v = mesh.verts_v3
    length = np.linalg.norm(v[edges[keep, 0]] - v[edges[keep, 1]], axis=1)
    return float(np.median(length / uv_length[keep]))


def finish_free(mesh: UVMesh, smooth: int, relax: int, anchor: float = 1e-3, inner: int = 10,
                timings: dict[str, float] | None = None) -> UVMesh:
    """The mesh (welded or not, canvas UVs) after ``smooth`` Taubin iterations and ``relax`` steps of the isometric
    relax toward its canvas edge lengths at the texel scale measured after smoothing.

    Args:
        anchor: the relax's pull toward where it starts (:class:`~diffgi.relax.EdgeRelax`).
        inner: conjugate-gradient iterations per relax step.
        timings: adds the seconds of ``smooth`` and ``relax`` to it.

    Raises:
        ValueError: negative counts, or a mesh without UVs or faces.
    """
    import time

    from diffgi.relax import EdgeRelax, rest_edges
    from diffgi.smooth import TaubinSmooth

    if smooth < 0 or relax < 0:
        raise ValueError(f"smooth and relax must be >= 0, got {smooth} and {relax}")
    timings = {} if timings is None else timings
    t = time.perf_counter()
    verts = mesh.verts_v3
    if smooth > 0:
        verts = TaubinSmooth(rest_edges(mesh)[0], len(verts))(verts, smooth)
        now = time.perf_counter()
        timings["smooth"] = timings.get("smooth", 0.0) + now - t
        t = now
    out = replace(mesh, verts_v3=np.asarray(verts, dtype=mesh.verts_v3.dtype))
    if relax > 0:
        relaxed = EdgeRelax(out, anchor, uv_scale=texel_scale(out), inner=inner)(out.verts_v3, relax)
        out = replace(out, verts_v3=relaxed.astype(mesh.verts_v3.dtype))
        timings["relax"] = timings.get("relax", 0.0) + time.perf_counter() - t
    return out

"""From decoded positions to a drape's finished mesh: the plan's mesh of a position map, its finish, and the coarse
finish a full-resolution drape may run first.

A drape (:class:`~diffgi.pipeline.DrapePipeline`) decodes a position map, averages it down to its mesh's resolution
and blends it onto the mesh of its plan (:mod:`diffgi.plan_ahead`), then finishes that mesh (:class:`~diffgi.finish.
Finish`: smoothing, the relax, push-outs). A coarse-first drape (``PipelineConfig.finish_coarsen``) runs the finish
on the mesh planned at a coarser resolution first (:func:`coarse_moved`) and adds what it moved each pixel by to the
full mesh's positions before a few fine rounds. A preview meshes the preview decoder's positions the same way.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from diffgi.finish_offset import carried, finish_offset, upsampled
from diffgi.mesh import UVMesh
from diffgi.plan_ahead import Prepared, downsample


@dataclass(frozen=True)
class FinishSteps:
    """How much finishing a mesh gets: ``smooth`` Taubin iterations, then ``relax`` relax steps in ``rounds`` rounds
    (each followed by the push-out), at ``inner`` conjugate-gradient iterations a step (``None``: the finish's own)."""

    smooth: int
    relax: int
    rounds: int
    inner: int | None = None


@dataclass(frozen=True)
class Meshed:
    """A finished mesh: ``mesh`` (metres), ``seam_gap`` ``(S,)`` each seam's largest 3D gap before welding (metres),
    ``pushed`` the vertices pushed out of the body in any round, ``offset`` ``(3, r, r)`` what the finish moved each
    pixel by (``None`` unless asked for)."""

    mesh: UVMesh
    seam_gap: np.ndarray
    pushed: int
    offset: np.ndarray | None


def coarse_moved(cprep: Prepared, position_3rr: np.ndarray, resolution: int, steps: FinishSteps, collider,
                 clearance: float, timings: dict[str, float], between: Callable[[], None] | None) -> np.ndarray:
    """``(R R, 3)`` metres: what the finish moves each pixel of a ``resolution``-pixel (``R``) position map by when
    it runs on the coarser mesh of ``cprep`` from ``(3, R', R')`` positions (``R'`` any multiple of that mesh's
    resolution, averaged down to it), interpolated bilinearly between the coarse pixels
    (:func:`~diffgi.finish_offset.upsampled`).

    Args:
        steps: the coarse finish's smoothing and relax.
        collider: pushes the vertices out of the body after each round (``None``: no push-out); the push-out goes
            back toward the plan's starts where it made them.
        timings: adds the seconds of ``smooth``, ``relax`` and ``collide`` to it.
        between: called before each round (a drape's cancellation check).
    """
    r_c = cprep.resolution
    before = np.asarray(cprep.plan.blend @ downsample(position_3rr, r_c).reshape(3, -1).T.astype(np.float64))
    after, _ = cprep.finish(before, steps.smooth, steps.relax, steps.rounds, collider, clearance, timings,
                            cprep.starts_v3 if collider is not None else None, between)
    moved = finish_offset(cprep.plan.blend, before, after, r_c)
    return upsampled(moved, resolution).reshape(3, -1).T.astype(np.float64)


def finished_mesh(prep: Prepared, position_3rr: np.ndarray, steps: FinishSteps, collider, clearance: float,
                  timings: dict[str, float], between: Callable[[], None] | None = None,
                  carry_3rr: np.ndarray | None = None, moved_p3: np.ndarray | None = None,
                  keep_offset: bool = False, meshed: Callable[[], None] | None = None) -> Meshed:
    """Mesh ``(3, R', R')`` positions (metres; ``R'`` a multiple of the plan's resolution ``r``, averaged down to it)
    on ``prep``'s plan and finish the mesh.

    Args:
        steps: the finish's smoothing and relax.
        collider: as for :func:`coarse_moved`.
        timings: adds the seconds of ``weld`` (the mesh and its seam gaps), ``smooth``, ``relax`` and ``collide``.
        between: called before each round of the finish.
        carry_3rr: ``(3, r', r')`` metres added to the positions first, carried to ``r``
            (:func:`~diffgi.finish_offset.carried`): what an earlier drape's finish moved each pixel by.
        moved_p3: ``(r r, 3)`` metres added to the positions after the seam gaps are measured and before the
            finish (a coarse finish's :func:`coarse_moved`); the offset is then measured from before it.
        keep_offset: measure what the finish (with ``moved_p3``) moved each pixel by (:attr:`Meshed.offset`).
        meshed: called once the mesh is made, before the finish (a drape's cancellation check).
    """
    t = time.perf_counter()
    plan = prep.plan
    flat = downsample(position_3rr, prep.resolution).reshape(3, -1).T.astype(np.float64)  # (r r, 3)
    if carry_3rr is not None:
        flat = flat + carried(carry_3rr, prep.resolution).reshape(3, -1).T
    decoded_v3 = np.asarray(plan.blend @ flat)
    gap = plan.weld.gaps(np.asarray(plan.dms_blend @ flat)) if plan.weld is not None else np.zeros((0, 2))
    timings["weld"] = timings.get("weld", 0.0) + time.perf_counter() - t
    if meshed is not None:
        meshed()
    verts_v3 = decoded_v3 if moved_p3 is None else np.asarray(plan.blend @ (flat + moved_p3))
    verts_v3, moved_any = prep.finish(verts_v3, steps.smooth, steps.relax, steps.rounds, collider, clearance,
                                      timings, prep.starts_v3 if collider is not None else None, between,
                                      steps.inner)
    offset = finish_offset(plan.blend, decoded_v3, verts_v3, prep.resolution) if keep_offset else None
    return Meshed(replace(plan.mesh, verts_v3=verts_v3), gap[:, 1] if len(gap) else np.zeros(0),
                  int(moved_any.sum()), offset)

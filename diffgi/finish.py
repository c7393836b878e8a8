"""The finish of a learned drape: what turns the welded mesh of a decoded geometry image into cloth.

Three stages, in this order (:class:`Finish`):

- Taubin smoothing (:mod:`diffgi.smooth`): the pixel-scale roughness and sharp folds of the decoded positions;
- the isometric relax (:mod:`diffgi.relax`): every edge pulled to its length in the pattern;
- the push-out of the body (:class:`~diffgi.garment.collision.BodyCollider`), after each of the relax's rounds, so
  that the next round mends what pushing vertices out of the body stretched: to the nearest surface, or, given
  where each vertex started (the pattern's placement, :func:`~diffgi.garment.layout.mesh_placement`), back toward
  it to where it leaves the body, which keeps a leg or sleeve the generator put into a limb on its own side of it.
  The push-outs after the first look only at the vertices that may have come near the body since
  (:class:`~diffgi.garment.collision.Band`: the tee's five push-outs 203 -> 86 ms, the same vertices).

A :class:`Finish` is made once per mesh topology (a pattern in a layout) and applied to any positions of it. Its
systems may be built on another thread (:mod:`diffgi.plan_ahead` builds them while the networks run): each is
built once, under a lock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from diffgi.garment.collision import Band
from diffgi.mesh import UVMesh
from diffgi.relax import EdgeRelax, rest_edges
from diffgi.smooth import TaubinSmooth


def rounds_of(steps: int, rounds: int) -> list[int]:
    """``steps`` relax steps split into at most ``rounds`` rounds as evenly as they go (``[0]`` for none)."""
    split = [steps // rounds + (i < steps % rounds) for i in range(rounds)]
    return [n for n in split if n > 0] or [0]


class Finish:
    """Smoothing, the relax and the push-out of one mesh topology; the smoother and the relaxer are built on
    first use (a preview that only smooths never builds the relax's system).

    Args:
        mesh: the planned (welded) mesh, with pattern-cm UVs (its rest shape).
        anchor: the relax's pull toward where it starts (:class:`~diffgi.relax.EdgeRelax`).
        inner: conjugate-gradient iterations per relax step.
    """

    def __init__(self, mesh: UVMesh, anchor: float, inner: int) -> None:
        self.mesh, self.anchor, self.inner = mesh, anchor, inner
        self._lock = threading.Lock()
        self._relaxer: EdgeRelax | None = None
        self._smoother: TaubinSmooth | None = None

    @property
    def relaxer(self) -> EdgeRelax:
        """The isometric relax of the mesh, built on first use."""
        with self._lock:
            if self._relaxer is None:
                self._relaxer = EdgeRelax(self.mesh, self.anchor, inner=self.inner)
            return self._relaxer

    @property
    def smoother(self) -> TaubinSmooth:
        """The Taubin smoothing of the mesh (over its edges), built on first use."""
        with self._lock:
            if self._smoother is None:
                self._smoother = TaubinSmooth(rest_edges(self.mesh)[0], len(self.mesh.verts_v3))
            return self._smoother

    def __call__(self, verts_v3: np.ndarray, smooth: int, relax: int, rounds: int, collider=None,
                 clearance: float = 0.0, timings: dict[str, float] | None = None,
                 starts_v3: np.ndarray | None = None,
                 between_rounds: Callable[[], None] | None = None,
                 inner: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Finish ``(V, 3)`` positions (metres) of the mesh.

        Args:
            smooth: Taubin iterations (``0``: none).
            relax: relax steps in all (``0``: none), split into ``rounds`` rounds (:func:`rounds_of`).
            collider: pushes vertices out of the body after each round (``None``: no push-out).
            clearance: metres between the body and a pushed-out vertex.
            timings: adds the seconds of ``smooth``, ``relax`` and ``collide`` to it.
            starts_v3: ``(V, 3)`` where each vertex started (metres): the push-out goes back toward it
                (:meth:`~diffgi.garment.collision.BodyCollider.push_out_toward`); ``None``: to the nearest surface.
            between_rounds: called before each round (a drape's cancellation check, which raises to stop it).
            inner: conjugate-gradient iterations per relax step (default the finish's own).

        Returns:
            The finished positions ``(V, 3)`` and which vertices were pushed out in any round ``(V,)`` bool.
        """
        timings = {} if timings is None else timings
        t = time.perf_counter()

        def lap(stage: str) -> None:
            nonlocal t
            now = time.perf_counter()
            timings[stage] = timings.get(stage, 0.0) + now - t
            t = now

        if smooth > 0:
            verts_v3 = self.smoother(verts_v3, smooth)
            lap("smooth")
        moved_any = np.zeros(len(verts_v3), dtype=bool)
        band = Band()  # each push-out after the first looks only at the vertices that may have come near the body
        for steps in rounds_of(relax, rounds):
            if between_rounds is not None:
                between_rounds()
            if steps > 0:
                verts_v3 = self.relaxer(verts_v3, steps, inner)
                lap("relax")
            if collider is not None:
                verts_v3, moved = (collider.push_out(verts_v3, clearance, band=band) if starts_v3 is None
                                   else collider.push_out_toward(verts_v3, starts_v3, clearance, band=band))
                moved_any |= moved
                lap("collide")
        return verts_v3, moved_any

"""The pattern's half of a learned drape, made on a thread of its own while the networks run.

What a :class:`~diffgi.pipeline.DrapePipeline` drape needs besides the decoded positions depends on the pattern
alone: the mesh plan (DMS topology, seam weld and the blends of :mod:`diffgi.mesh_plan`), the finish's smoothing
and relax systems (:class:`~diffgi.finish.Finish`) and, for the push-out toward the start, where each vertex
starts. For a
new pattern (every edit is one) these cost as much as the sampling and the decode (the tee: plan 320 ms and
smoother 94 ms against 690 ms of networks, one thread each). :class:`PlanAhead` makes them on one background
thread, started as soon as the pattern's TSDF is known, so they are ready, or nearly, when the decode is done;
ONNX Runtime and torch release the interpreter lock while they compute, so the two use two cores. A drape that
finishes on a coarser mesh first starts that plan first and runs its coarse finish while the full-resolution
plan is still being made.

The work is kept per key for the last few patterns (a preview and the full drape after it share it); a failed
job is not kept, so the next call tries again and raises the same error where it is made.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from diffgi.charts import Layout
from diffgi.finish import Finish
from diffgi.geometry_image import GeometryImage, GIMeta
from diffgi.mesh_plan import MeshPlan, mesh_plan

T = TypeVar("T")


class PlanAhead(Generic[T]):
    """Jobs made once per key on one background thread; the last ``size`` keys' results are kept.

    Args:
        size: keys kept (the oldest is dropped first).
    """

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._jobs: OrderedDict[Hashable, Future[T]] = OrderedDict()
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None

    def start(self, key: Hashable, make: Callable[[], T]) -> Future[T]:
        """The job of ``key``: the one already started or made, else ``make`` started now on the background thread."""
        with self._lock:
            job = self._jobs.get(key)
            if job is None:
                job = self._jobs[key] = self._thread().submit(make)
                while len(self._jobs) > self.size:
                    self._jobs.popitem(last=False)
            else:
                self._jobs.move_to_end(key)
            return job

    def then(self, job: Future[T], more: Callable[[T], object]) -> None:
        """Run ``more(result)`` on the background thread after the jobs started so far, once ``job`` (one of them)
        is done; nothing if it failed (its error is raised where its result is asked for)."""
        def run() -> None:
            if job.exception() is None:
                more(job.result())

        with self._lock:
            self._thread().submit(run)

    def _thread(self) -> ThreadPoolExecutor:
        """The background thread, started on first use (call with the lock held)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="diffgi-plan")
        return self._pool

    def result(self, key: Hashable, job: Future[T]) -> T:
        """Wait for ``job`` (started for ``key``) and give its result; a job that failed is forgotten and its
        error raised here."""
        try:
            return job.result()
        except BaseException:
            with self._lock:
                if self._jobs.get(key) is job:
                    del self._jobs[key]
            raise

    def __len__(self) -> int:
        return len(self._jobs)


@dataclass(frozen=True)
class Prepared:
    """What a drape of one pattern at one extraction resolution needs besides the decoded positions.

    Attributes:
        plan: the mesh plan at ``resolution``.
        finish: the finish of the plan's mesh, its smoother built.
        starts_v3: ``(V, 3)`` where each vertex starts (metres), for the push-out toward the start; ``None`` when
            the drape pushes out to the nearest surface.
        resolution: pixels a side of the position map the plan's blends read.
    """

    plan: MeshPlan
    finish: Finish
    starts_v3: np.ndarray | None
    resolution: int


def prepare(pattern, layout: Layout, meta: GIMeta, tsdf_rr: np.ndarray, chart_rr: np.ndarray, weld: bool,
            anchor: float, inner: int, starts: bool, resolution: int | None = None,
            relax: bool = False) -> Prepared:
    """Make the pattern's half of a drape (on any thread).

    Args:
        pattern: the pattern draped.
        layout: its chart layout.
        meta: the geometry image's metadata (its resolution is the TSDF's).
        tsdf_rr, chart_rr: the pattern's exact TSDF (base pixels) and chart map at ``meta.resolution``.
        weld: weld the sewn edges.
        anchor, inner: the relax's settings (:class:`~diffgi.finish.Finish`).
        starts: make the vertices' starts (:func:`~diffgi.garment.layout.mesh_placement`).
        resolution: plan the mesh at this coarser resolution (the pattern's TSDF and chart map made afresh there);
            ``None``: at ``meta.resolution``.
        relax: build the relax's system too (else it is built where it is first used).

    Raises:
        ValueError: a TSDF with no surface at the resolution.
    """
    from dataclasses import replace

    r = meta.resolution if resolution is None else int(resolution)
    if r != meta.resolution:
        from diffgi.garment.layout import pattern_fields

        tsdf_rr, chart_rr = pattern_fields(pattern, layout, r, meta.truncation)
        meta = replace(meta, resolution=r)
    # the plan reads the TSDF and the chart map only: the positions do not change it (tests/diffgi/test_plan_ahead)
    gi = GeometryImage(np.zeros((3, r, r), dtype=np.float32), tsdf_rr.astype(np.float32), chart_rr, meta)
    plan = mesh_plan(pattern, layout, gi, weld)
    finish = Finish(plan.mesh, anchor, inner)
    finish.smoother  # noqa: B018 (built here, off the drape's path)
    if relax:
        finish.relaxer  # noqa: B018
    placed = None
    if starts:
        from diffgi.garment.layout import mesh_placement

        placed = mesh_placement(pattern, plan.mesh)
    return Prepared(plan, finish, placed, r)


def downsample(position_3rr: np.ndarray, resolution: int) -> np.ndarray:
    """``(3, R, R)`` -> ``(3, r, r)`` positions, each the mean of the ``(R / r)^2`` pixels it covers (``R / r`` a whole
    number); its pixel centres are then where the coarse TSDF's are."""
    big = position_3rr.shape[-1]
    f = big // resolution
    if f * resolution != big:
        raise ValueError(f"a {big}^2 position map does not divide into {resolution}^2 pixels")
    if f == 1:
        return position_3rr
    return position_3rr.reshape(3, resolution, f, resolution, f).mean(axis=(2, 4), dtype=np.float64).astype(np.float32)

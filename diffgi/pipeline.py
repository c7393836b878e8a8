"""Generation pipelines: condition -> latent -> VAE decode -> GeometryImage -> DMS -> welded mesh.

- :class:`DrapePipeline` (here): a drawn sewing pattern -> its draped garment (UNet-Tiny
  on the pattern's exact TSDF, and its panels' placement on the body). The decoded TSDF is replaced by the pattern's own
  (switchable), so the garment's edges are exactly the drawn edges; sewn edges
  are welded, the pixel-scale roughness smoothed away (:mod:`diffgi.smooth`, ``PipelineConfig.smooth``), the
  edges pulled to their lengths in the pattern (:mod:`diffgi.relax`, ``PipelineConfig.relax``) in rounds with
  the push-out of the body (the three make :mod:`diffgi.finish`); local edits re-sample only inside a latent mask.
- :class:`LabelPipeline`: a garment family name -> a garment (label DiT, CFG), and
  :class:`ImagePipeline`: a front-view normal map -> a garment (image DiT on DINOv2 tokens); both in
  :mod:`diffgi.free_pipelines`, named here too.

The folder format and the sampler and decoder calls they share are :mod:`diffgi.pipeline_base`'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch

from diffgi.charts import Layout
from diffgi.drape_mesh import FinishSteps, coarse_moved, finished_mesh
from diffgi.finish_offset import carried
from diffgi.free_pipelines import ImagePipeline, LabelPipeline
from diffgi.geometry_image import GeometryImage
from diffgi.mesh import UVMesh
from diffgi.mesh_plan import nearest_chart
from diffgi.paths import default_weights
from diffgi.pipeline_base import NO_PREVIEW, NO_STUDENT, _Pipeline, _timed, _with  # noqa: F401 (_with: named here for tests)
from diffgi.pipeline_config import CONFIG, TASKS, GarmentResult, PipelineConfig
from diffgi.plan_ahead import PlanAhead, Prepared, prepare
from diffgi.region_edit import KEPT_LATENTS, REGION_HALO, REGION_SHARE, RegionDecoding  # noqa: F401 (named here)
from diffgi.runtime import torch_threads

__all__ = ["CONFIG", "TASKS", "DrapeCancelled", "DrapePipeline", "Edit", "GarmentResult", "ImagePipeline",
           "LabelPipeline", "PipelineConfig", "default_weights"]


class DrapeCancelled(Exception):
    """A drape stopped at a stage boundary because its ``cancel`` callback said so (a newer request superseded it)."""


def _go_on(cancel: Callable[[], bool] | None, stage: str) -> None:
    """Raise :class:`DrapeCancelled` if ``cancel`` says so (checked after ``stage``)."""
    if cancel is not None and cancel():
        raise DrapeCancelled(f"the drape was cancelled after its {stage}")


@dataclass(frozen=True)
class Edit:
    """A local edit: re-drape only the changed panels of a previous result, the rest held to its latent."""

    previous: GarmentResult
    panels: tuple[str, ...]


class DrapePipeline(RegionDecoding, _Pipeline):
    """A sewing pattern -> its draped garment (UNet-Tiny on the pattern's exact TSDF)."""

    default_folder = "drape"

    @staticmethod
    def _generator_class():
        from diffgi.models.unet import UNetTiny

        return UNetTiny

    def _probe_condition(self) -> dict[str, torch.Tensor]:
        from diffgi.models.conditioning import CONDITION_CHANNELS

        r = self.config.resolution
        g = torch.Generator().manual_seed(1)
        return {"occupancy": torch.rand((2, CONDITION_CHANNELS[self.config.condition], r, r), generator=g) * 2 - 1}

    def condition(self, pattern, layout: Layout | None = None) -> tuple[torch.Tensor, np.ndarray, np.ndarray, Layout]:
        """The generator's condition for a pattern.

        Returns:
            ``(cond_1crr, tsdf_rr, chart_rr, layout)``: the map the UNet sees
            (:func:`~diffgi.models.conditioning.pattern_condition`: ``tsdf / truncation``,
            ``+-1``, or the TSDF and the panels' placement in the position frame), the exact
            TSDF in base pixels, the panel index of every pixel (``-1`` outside) and the layout.

        Raises:
            ValueError: an empty pattern.
        """
        from diffgi.garment.layout import pattern_fields, pattern_layout, placement_map
        from diffgi.models.conditioning import pattern_condition

        if not pattern.panels:
            raise ValueError("the pattern has no panels; draw or load one first")
        c = self.config
        layout = layout or pattern_layout(pattern, c.base_resolution)
        tsdf, chart = pattern_fields(pattern, layout, c.resolution, c.truncation)
        if not (tsdf > 0).any():
            raise ValueError("the pattern's panels cover no pixel of the canvas; are they degenerate?")
        m = torch.from_numpy(np.clip(tsdf / c.truncation, -1, 1).astype(np.float32))[None, None]
        placement = None
        if c.condition == "tsdf+placement":
            placement = torch.from_numpy(self._to_frame(placement_map(pattern, layout, chart)))[None]
        return pattern_condition(m, c.condition, placement), tsdf, chart, layout

    def edit_mask(self, charts: list[np.ndarray], panels: list[int], grow: int = 1) -> torch.Tensor:
        """``(1, 1, h, w)`` latent mask (1 = re-sample) over the pixels of ``panels`` in any of the chart maps
        (before and after the edit), grown by ``grow`` latent cells."""
        from scipy import ndimage

        h = self.config.resolution // 8
        hit = np.logical_or.reduce([np.isin(c, panels) for c in charts])
        sel = hit.reshape(h, 8, h, 8).any(axis=(1, 3))
        if grow > 0:
            sel = ndimage.binary_dilation(sel, iterations=grow)
        return torch.from_numpy(sel.astype(np.float32))[None, None]

    def __call__(self, pattern, seed: int = 0, steps: int | None = None, exact_boundary: bool = True,
                 weld: bool = True, edit: Edit | None = None, collide: bool = True,
                 latent: tuple[torch.Tensor, Layout] | None = None, relax: int | None = None,
                 ensemble: int | None = None, smooth: int | None = None,
                 mesh_resolution: int | None = None, keep_for_edits: bool = False,
                 region_decode: bool = False, preview_decode: bool = False,
                 carry_finish: bool = False, student: bool | None = None,
                 cancel: Callable[[], bool] | None = None,
                 on_preview: Callable[[GarmentResult], None] | None = None) -> GarmentResult:
        """Drape a pattern.

        Args:
            pattern: a :class:`~diffgi.garment.pattern.Pattern`.
            seed: the noise seed (the same seed gives the same garment). With ``config.ensemble = k``
                the latent is the mean of ``k`` samples whose noise comes from this one seed.
            steps: sampler steps (default the pipeline's).
            exact_boundary: replace the decoded TSDF by the pattern's exact one.
            weld: weld the sewn edges into one connected mesh.
            edit: re-sample only the edited panels of a previous result (same
                seed, same layout when the edit fits in it; else a full drape).
            collide: push vertices that end up inside the mannequin (:attr:`body`)
                out to :attr:`clearance` (``GarmentResult.pushed_out`` counts them).
            latent: ``(z, layout)``: decode this normalised ``(1, 4, h, w)`` latent, made in this
                chart layout of the pattern, instead of sampling one (``seed``, ``steps`` and ``edit``
                are then unused), e.g. an encoded geometry image, to measure the VAE's share of an error.
            relax: steps of the isometric relax (:class:`~diffgi.relax.EdgeRelax`, anchor
                ``config.relax_anchor``) after welding and before the push-out; default ``config.relax``,
                ``0`` none. The steps run in ``config.relax_rounds`` rounds, each followed by the push-out
                (with ``collide``), so the relax mends what pushing vertices out of the body stretched.
            ensemble: samples averaged into the latent, ``k`` (default ``config.ensemble``); the
                samples' noise is the first ``k`` rows of the seed's noise, so ``ensemble=1`` gives the
                latent of a pipeline configured with ``ensemble = 1`` at the same seed, bit for bit
                (e.g. a quick preview of a pipeline that averages several). Unused with ``latent``.
            smooth: iterations of Taubin smoothing (:class:`~diffgi.smooth.TaubinSmooth`) after welding and
                before the relax; default ``config.smooth``, ``0`` none.
            mesh_resolution: extract the mesh at this coarser resolution (``config.resolution`` divided by a
                power of two, at least 32), from the decoded positions averaged over the pixels each coarse
                pixel covers and the pattern's exact TSDF there: about a quarter of the vertices at half the
                resolution, for a quick preview. Default ``config.resolution``. The result's geometry image is
                the decoded one at ``config.resolution`` either way. Needs ``exact_boundary``.
            keep_for_edits: decode recording the decoder's GroupNorm statistics, kept for the last
                :data:`KEPT_LATENTS` results, so that a ``region_decode`` edit of this result decodes only its window
                (by the runtime's recording decoder: the decode's own time).
            region_decode: with an ``edit`` of a result made with ``keep_for_edits`` (in the same layout), decode only
                the windows of the latent cells the edit re-sampled (one per connected piece), grown by a halo
                (:func:`~diffgi.models.region_decode.decode_region`), and take every other pixel's position from
                the previous result's geometry image: the held panels stay exactly where they were. A quick preview
                of a local edit; otherwise (or when the window is most of the latent) the whole decode.
            preview_decode: decode by the pipeline's preview decoder (:attr:`preview`, trained to give the full
                decoder's positions averaged 2 x 2) and mesh at its resolution (``config.resolution / 2``; so
                ``mesh_resolution`` must be that or unset): about a sixth of the decode's time, for the quick first
                drape of an edit. The result's geometry image holds those positions repeated to
                ``config.resolution``. Needs ``exact_boundary``; ``region_decode`` is then unused.
            carry_finish: with an ``edit`` of a result made with ``keep_for_edits`` (in the same layout), add what
                that drape's finish moved each pixel by (``GarmentResult.finish_offset``) to the positions before
                they are meshed, so a preview without a relax shows the held panels where the full drape put them
                and the edited ones finished as their old selves were.
            student: take the latent from the pipeline's student (:attr:`student`, trained to give the mean of the
                generator's ensemble) in one network evaluation, instead of sampling: ``seed``, ``steps`` and
                ``ensemble`` are then unused. With an ``edit`` the held cells are the previous latent's, as in
                sampling. Default ``config.use_student``; ``False`` samples.
            cancel: called at each stage boundary (after the condition, the sampling, the decode, the mesh and
                each round of the finish); when it returns ``True`` the drape stops with :class:`DrapeCancelled`.
            on_preview: called once, part way, with a quick preview of this drape: its own latent decoded by the
                preview decoder and meshed, smoothed and pushed out at that decoder's resolution, an edit's held
                panels moved as the previous drape's finish moved them (what ``preview_decode=True, relax=0,
                carry_finish=True`` makes of the same latent), before the full decode: the preview and the drape
                share the condition, the latent and the coarse plan. The drape is the same with or without it.
                Unused without a preview decoder or ``exact_boundary``, and by a ``preview_decode`` or
                ``region_decode`` drape.

        The pattern's half of the drape (the mesh plan and the finish's systems, :mod:`diffgi.plan_ahead`) is made
        on a background thread while the networks run, and kept for the last few patterns.

        Raises:
            DrapeCancelled: ``cancel`` said so.
            ValueError: an empty or degenerate pattern, a latent of the wrong shape or layout, a
                negative ``relax`` or ``smooth``, an ``ensemble`` below 1, or a ``mesh_resolution`` that is not
                the resolution over a power of two (or without ``exact_boundary``), or ``preview_decode`` without
                a preview decoder, without ``exact_boundary`` or with another ``mesh_resolution``, or ``student``
                without a student.
        """
        from diffgi.garment.layout import keep_layout, seams_meta

        c = self.config
        relax = c.relax if relax is None else relax
        if relax < 0:
            raise ValueError(f"relax must be >= 0 steps, got {relax}")
        k = c.ensemble if ensemble is None else int(ensemble)
        if k < 1:
            raise ValueError(f"ensemble must be >= 1 sample, got {ensemble}")
        student = c.use_student if student is None else student
        if student:
            if self.student is None:
                raise ValueError(NO_STUDENT)
            k = 1
        smooth = c.smooth if smooth is None else smooth
        if smooth < 0:
            raise ValueError(f"smooth must be >= 0 iterations, got {smooth}")
        r_mesh = self._mesh_resolution(mesh_resolution, exact_boundary)
        if preview_decode:
            r_mesh = self._preview_resolution(mesh_resolution, exact_boundary)
        early = self.plan_ahead
        quick = on_preview is not None and self.preview is not None and exact_boundary and not preview_decode \
            and not region_decode  # a preview on the way, from the preview decoder
        # a full-resolution drape with a relax may finish on a coarser mesh first (config.finish_coarsen)
        coarse_first = (c.finish_coarsen > 1 and relax > 0 and exact_boundary and not preview_decode
                        and r_mesh == c.resolution and r_mesh // c.finish_coarsen >= 32)
        # with a preview on the way, a coarse-first drape plans its full mesh and builds its relax's systems after the
        # preview (needed only for the finish, they would compete with the preview for the cores and the
        # interpreter lock)
        later = quick and coarse_first and early
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        mask = None
        if latent is not None:
            z, given = latent
            h = self.config.resolution // 8
            if tuple(z.shape) != (1, 4, h, h):
                raise ValueError(f"the latent is {tuple(z.shape)}; this pipeline decodes (1, 4, {h}, {h})")
            if [ch.name for ch in given.charts] != pattern.panel_names:
                raise ValueError(f"the latent's layout has the charts {[ch.name for ch in given.charts]}, not the "
                                 f"pattern's panels {pattern.panel_names}")
            cond, tsdf, chart, layout = self.condition(pattern, given)
            ahead, cahead = self._start(pattern, layout, tsdf, chart, weld, r_mesh, early and exact_boundary,
                                        coarse_first, relax > 0 and not later, not later)
            t = _timed(timings, "condition", t0)
        else:
            kept = keep_layout(edit.previous.layout, pattern) if edit is not None and edit.previous.layout else None
            cond, tsdf, chart, layout = self.condition(pattern, kept)
            ahead, cahead = self._start(pattern, layout, tsdf, chart, weld, r_mesh, early and exact_boundary,
                                        coarse_first, relax > 0 and not later, not later)
            noise = self._noise(seed, k)
            mask = reference = None
            if kept is not None:  # the edit fits in the previous layout: hold everything but the edited panels
                names = pattern.panel_names
                mask = self.edit_mask([chart, edit.previous.gi.chart],
                                      [names.index(p) for p in edit.panels if p in names])
                reference = edit.previous.latent
            t = _timed(timings, "condition", t0)
            _go_on(cancel, "condition")
            if student:
                z = self._sample_student({"occupancy": cond}, mask, reference)
            else:
                z = self._sample(noise, {"occupancy": cond.expand(k, -1, -1, -1)}, None, steps,
                                 None if mask is None else mask.expand(k, -1, -1, -1),
                                 None if reference is None else reference.expand(k, -1, -1, -1))
            if k > 1:  # the mean of the samples: the drape is one garment, not a distribution of them
                z = z.mean(0, keepdim=True)
                if mask is not None:  # held cells stay the previous latent bit for bit
                    z = torch.where(mask == 0, reference, z)
        t = _timed(timings, "sampling", t)
        _go_on(cancel, "sampling")
        boxes = self._windows(mask, edit) if region_decode and exact_boundary and not preview_decode else None
        collider = self.collider if collide else None
        between = None if cancel is None else lambda: _go_on(cancel, "finish round")
        coarse_steps = FinishSteps(smooth, relax, c.relax_rounds)
        moved = None  # (R R, 3) what the coarse finish moved each pixel by, once it has run
        from_preview = coarse_first and c.coarse_decode == "preview" and cahead is not None and boxes is None
        if quick or from_preview:  # the preview decoder's (3, r, r) positions first
            first = self._positions(self._decode_preview(z))
            t = _timed(timings, "decode", t)
        if quick:
            on_preview(self._preview_of(pattern, layout, tsdf, chart, weld, first, z, edit, mask, collider))
            t = _timed(timings, "preview", t)
            if later:  # what the preview did not need: the full-resolution plan and the relax's systems
                ahead, cahead = self._start(pattern, layout, tsdf, chart, weld, r_mesh, True, coarse_first, relax > 0)
        if from_preview:  # the coarse finish from the preview decoder's positions, the full decode beside it
            decoding = self._beside.submit(self._decode_on, self.network_threads or torch.get_num_threads(), z,
                                           keep_for_edits)
            try:
                cprep = self._plans.result(*cahead)
                t = _timed(timings, "dms", t)
                moved = coarse_moved(cprep, first, r_mesh, coarse_steps, collider, self.clearance, timings, between)
            except BaseException:
                decoding.cancel()
                raise
            t = time.perf_counter()
            x = decoding.result()
            coarse, pos = None, self._positions(x)
        elif preview_decode:
            x, coarse = None, self._positions(self._decode_preview(z))
            pos = carried(coarse, c.resolution)  # repeated to the geometry image's resolution
        elif boxes is not None:
            x, coarse, pos = None, None, self._region_positions(z, boxes, edit.previous)
        else:
            x = self._decode(z, keep=keep_for_edits)
            coarse, pos = None, self._positions(x)
        t = _timed(timings, "decode", t)
        if not exact_boundary:
            tsdf = (x[3].clamp(-1, 1) * self.config.truncation).numpy().astype(np.float32)
            chart = nearest_chart(chart, tsdf)
        gi = GeometryImage(pos, tsdf.astype(np.float32), chart, self._meta(layout, seams_meta(pattern), pattern.name))
        t = _timed(timings, "decode", t)
        _go_on(cancel, "decode")
        if exact_boundary and ahead is None:  # plan_ahead off: the pattern's half made now, after the decode
            ahead, cahead = self._start(pattern, layout, tsdf, chart, weld, r_mesh, True, coarse_first, relax > 0)
        if coarse_first and moved is None:  # the finish on the coarser mesh first, while the full plan is made
            cprep = self._plans.result(*cahead)
            t = _timed(timings, "dms", t)
            moved = coarse_moved(cprep, gi.position, r_mesh, coarse_steps, collider, self.clearance, timings,
                                 between)
            t = time.perf_counter()
        if ahead is not None:
            prep = self._plans.result(*ahead)
        else:
            prep = prepare(pattern, layout, gi.meta, gi.tsdf, gi.chart, weld, c.relax_anchor, c.relax_inner,
                           collide and c.push_out == "start")
        _timed(timings, "dms", t)
        carry = edit.previous.finish_offset if carry_finish and mask is not None else None
        fine = FinishSteps(c.fine_smooth, c.fine_relax, c.fine_rounds, c.fine_inner or None) if coarse_first \
            else FinishSteps(smooth, relax, c.relax_rounds)
        done = finished_mesh(prep, gi.position if coarse is None else coarse, fine, collider, self.clearance,
                             timings, between, carry, moved, keep_for_edits, lambda: _go_on(cancel, "mesh"))
        timings["total"] = time.perf_counter() - t0
        return GarmentResult(done.mesh, gi, z, layout, timings, done.seam_gap, done.pushed, done.offset)

    def _preview_of(self, pattern, layout: Layout, tsdf: np.ndarray, chart: np.ndarray, weld: bool,
                    first_3rr: np.ndarray, z: torch.Tensor, edit: Edit | None, mask: torch.Tensor | None,
                    collider) -> GarmentResult:
        """The quick preview of a drape from its latent ``z`` and ``(3, r, r)`` preview decoder's positions: what a
        drape with ``preview_decode``, ``relax=0`` and ``carry_finish`` makes of the same latent (its own timings)."""
        from diffgi.garment.layout import seams_meta

        c = self.config
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        prep = self._plans.result(*self._prepare(pattern, layout, tsdf, chart, weld, first_3rr.shape[-1]))
        t = _timed(timings, "dms", t0)
        gi = GeometryImage(carried(first_3rr, c.resolution), tsdf.astype(np.float32), chart,
                           self._meta(layout, seams_meta(pattern), pattern.name))
        t = _timed(timings, "decode", t)
        carry = edit.previous.finish_offset if mask is not None else None
        done = finished_mesh(prep, first_3rr, FinishSteps(c.smooth, 0, c.relax_rounds), collider, self.clearance,
                             timings, carry_3rr=carry)
        timings["total"] = time.perf_counter() - t0
        return GarmentResult(done.mesh, gi, z, layout, timings, done.seam_gap, done.pushed, None)

    clearance: float = 0.003  # metres between the body and a pushed-out vertex
    # make the pattern's half of a drape on the background thread while the networks run (False: after the decode,
    # as a reference for benchmarks/bench_pipeline.py; the drape is the same either way)
    plan_ahead: bool = True

    @property
    def body(self) -> UVMesh:
        """The mannequin drapes are kept outside of (default: ``mannequin(Body())``); assignable."""
        if "_body" not in self.__dict__:
            from diffgi.garment.body import mannequin

            self.__dict__["_body"] = mannequin()
        return self.__dict__["_body"]

    @body.setter
    def body(self, mesh: UVMesh) -> None:
        self.__dict__["_body"] = mesh
        self.__dict__.pop("_collider", None)

    @property
    def collider(self):
        """The :class:`~diffgi.garment.collision.BodyCollider` of :attr:`body`, built on first use."""
        if "_collider" not in self.__dict__:
            from diffgi.garment.collision import BodyCollider

            self.__dict__["_collider"] = BodyCollider(self.body)
        return self.__dict__["_collider"]

    @property
    def _beside(self) -> ThreadPoolExecutor:
        """The thread the full decode runs on beside a coarse finish (``config.coarse_decode == "preview"``)."""
        if "_beside_pool" not in self.__dict__:
            self.__dict__["_beside_pool"] = ThreadPoolExecutor(1, thread_name_prefix="diffgi-decode")
        return self.__dict__["_beside_pool"]

    @property
    def _plans(self) -> PlanAhead[Prepared]:
        """The pattern halves of drapes (:mod:`diffgi.plan_ahead`), made ahead and kept for the last 8 (a pattern
        may have two: at the full resolution and at a preview's or a coarse finish's)."""
        if "_plan_ahead" not in self.__dict__:
            self.__dict__["_plan_ahead"] = PlanAhead(size=8)
        return self.__dict__["_plan_ahead"]

    def _start(self, pattern, layout: Layout, tsdf: np.ndarray, chart: np.ndarray, weld: bool, resolution: int,
               now: bool, coarse_first: bool, relax: bool, full: bool = True) -> tuple:
        """Start (``now``) the pattern's halves of a drape at ``resolution`` (unless not ``full``) and, with
        ``coarse_first``, at the coarse finish's: ``(ahead, coarse)``, each ``(key, job)`` or ``None``. The coarse one
        is started first (its finish runs first, while the full-resolution plan is still made); with ``relax`` each
        job builds its relax too. A coarse-first drape's fine rounds push out as ``config.fine_push_out`` says (its
        plan makes the vertices' starts only for a push-out toward them)."""
        if not now:
            return None, None
        c = self.config
        coarse = (self._prepare(pattern, layout, tsdf, chart, weld, resolution // c.finish_coarsen, relax)
                  if coarse_first else None)
        if not full:
            return None, coarse
        fine_starts = (c.fine_push_out or c.push_out) == "start" if coarse_first else None
        return self._prepare(pattern, layout, tsdf, chart, weld, resolution, relax, fine_starts), coarse

    def _prepare(self, pattern, layout: Layout, tsdf: np.ndarray, chart: np.ndarray, weld: bool,
                 resolution: int, relax: bool = False, starts: bool | None = None) -> tuple[tuple, Future]:
        """Start (or find) the pattern's half of a drape: ``(key, job)`` for :meth:`PlanAhead.result`; with ``relax``
        the relax's system is built after it on the same thread (the job is done without it: a preview that shares
        the plan need not wait for it), with ``starts`` the vertices' starts for the push-out toward them (default:
        ``config.push_out == "start"``)."""
        from diffgi.garment.layout import seams_meta

        c = self.config
        starts = c.push_out == "start" if starts is None else starts
        key = (pattern, layout, weld, resolution, c.relax_anchor, c.relax_inner, starts)
        meta = self._meta(layout, seams_meta(pattern), pattern.name)
        job = self._plans.start(key, lambda: prepare(pattern, layout, meta, tsdf, chart, weld, c.relax_anchor,
                                                     c.relax_inner, starts, resolution))
        if relax:
            self._plans.then(job, lambda made: made.finish.relaxer)
        return key, job

    def _decode_on(self, threads: int, z: torch.Tensor, keep: bool) -> torch.Tensor:
        """:meth:`_decode` on another thread, with ``threads`` intra-op threads (a thread's own count is not the
        caller's: OpenMP keeps one per thread), so the decode is the same as on the calling thread."""
        with torch_threads(threads):
            return self._decode(z, keep)

    def _preview_resolution(self, given: int | None, exact_boundary: bool) -> int:
        """The resolution of a ``preview_decode`` drape's mesh: the preview decoder's (see :meth:`__call__`)."""
        if self.preview is None:
            raise ValueError(NO_PREVIEW)
        if not exact_boundary:
            raise ValueError("preview_decode needs exact_boundary (the preview decoder gives no TSDF)")
        r = self.config.resolution // 8 * self.preview.upscale
        if given is not None and int(given) != r:
            raise ValueError(f"preview_decode meshes at the preview decoder's {r}^2; mesh_resolution={given} differs")
        return self._mesh_resolution(r, exact_boundary)

    def _mesh_resolution(self, given: int | None, exact_boundary: bool) -> int:
        """The resolution a drape's mesh is extracted at (see ``mesh_resolution`` in :meth:`__call__`)."""
        r = self.config.resolution
        if given is None or int(given) == r:
            return r
        given = int(given)
        f = r // given if given > 0 else 0
        if given < 32 or f * given != r or f & (f - 1):
            raise ValueError(f"mesh_resolution must be {r} over a power of two, at least 32, got {given}")
        if not exact_boundary:
            raise ValueError("mesh_resolution below the geometry image's needs exact_boundary (the pattern's TSDF)")
        return given

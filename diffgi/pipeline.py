"""Generation pipelines: condition -> latent -> VAE decode -> GeometryImage -> DMS -> welded mesh.

- :class:`DrapePipeline`: a drawn sewing pattern -> its draped garment (UNet-Tiny
  on the pattern's exact TSDF, and its panels' placement on the body). The decoded TSDF is replaced by the pattern's own
  (switchable), so the garment's edges are exactly the drawn edges; sewn edges
  are welded, the pixel-scale roughness smoothed away (:mod:`diffgi.smooth`, ``PipelineConfig.smooth``), the
  edges pulled to their lengths in the pattern (:mod:`diffgi.relax`, ``PipelineConfig.relax``) in rounds with
  the push-out of the body (the three make :mod:`diffgi.finish`); local edits re-sample only inside a latent mask.
- :class:`LabelPipeline`: a garment family name -> a garment (label DiT, CFG).
- :class:`ImagePipeline`: a front-view normal map -> a garment (image DiT on DINOv2 tokens).

A pipeline folder holds ``pipeline.json`` (task, sampler, latent statistics,
labels, frame), ``vae/`` and ``generator/`` (``config.json`` +
``model.safetensors`` each) and, for images, ``dino/``.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from diffgi import flow
from diffgi.atomic import write_text_atomic
from diffgi.charts import Layout
from diffgi.dms import extract
from diffgi.finish import Finish
from diffgi.geometry_image import GeometryImage, GIMeta
from diffgi.mesh import UVMesh
from diffgi.mesh_plan import MeshPlan, mesh_plan, nearest_chart
from diffgi.models.vae import DiffGIVAE
from diffgi.paths import default_weights
from diffgi.pipeline_config import CONFIG, TASKS, GarmentResult, PipelineConfig, read_config
from diffgi.runtime import Runtime, make_runtime, torch_threads

__all__ = ["CONFIG", "TASKS", "DrapePipeline", "Edit", "GarmentResult", "ImagePipeline", "LabelPipeline",
           "PipelineConfig", "default_weights"]

class _Pipeline:
    """Shared: the folder format, the sampler call and the decoding of a latent."""

    default_folder: str
    # intra-op threads of the networks (sampling and decoding); None: torch's setting, as every other stage.
    # Convolutions gain from every core where the small-op stages (DMS, the finish) stall one another
    # (benchmarks/bench_threads.py), so a drape process runs those on one thread and the networks on all.
    network_threads: int | None = None

    def __init__(self, vae: DiffGIVAE, generator: torch.nn.Module, config: PipelineConfig) -> None:
        self.vae = vae.eval()
        self.vae.ae.use_subpixel_upsampling()  # inference only: the same decode, fewer multiply-adds
        self.generator = generator.eval()
        self.runtime = Runtime("torch", self.generator, self.vae.decode)
        self.config = config

    # -- folders ---------------------------------------------------------------------------------------------
    def save_pretrained(self, folder: str | os.PathLike[str], shared_vae: str | os.PathLike[str] | None = None) -> None:
        """Write ``pipeline.json``, ``vae/`` and ``generator/``.

        Args:
            folder: the pipeline folder.
            shared_vae: write the VAE to this folder instead (e.g. one VAE beside several
                pipelines); ``pipeline.json`` records it relative to ``folder``.
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        vae_dir = Path(shared_vae) if shared_vae is not None else folder / "vae"
        self.vae.save_pretrained(vae_dir)
        self.config = replace(self.config, vae=Path(os.path.relpath(vae_dir, folder)).as_posix())
        self.generator.save_pretrained(folder / "generator")
        self._save_extra(folder)
        write_text_atomic(folder / CONFIG, json.dumps({"pipeline": type(self).__name__, **asdict(self.config)},
                                                      indent=1) + "\n")

    def _save_extra(self, folder: Path) -> None:
        pass

    @classmethod
    def from_pretrained(cls, folder: str | os.PathLike[str] | None = None, runtime: str | None = None):
        """Load a pipeline folder (default: the weights shipped in ``resources/weights``).

        ``runtime``: what runs the networks, ``onnx`` or ``torch`` (default ``$DIFFGI_RUNTIME``, else ``onnx``;
        see :mod:`diffgi.runtime`). The drape pipeline runs its generator and decoder by ONNX Runtime where it
        can, and falls back to torch (``pipe.runtime.reason`` says why).

        Raises:
            FileNotFoundError: a missing folder or part of it.
            ValueError: a folder of another pipeline, or parts that do not fit together.
        """
        folder = Path(folder) if folder is not None else default_weights() / cls.default_folder
        config = read_config(folder, cls.__name__)
        vae = DiffGIVAE.from_pretrained(folder / config.vae)
        generator = cls._generator_class().from_pretrained(folder / "generator")
        pipe = cls._assemble(folder, vae, generator, config)
        probe = pipe._probe_condition()
        if probe is not None:
            files = [folder / config.vae / "model.safetensors", folder / "generator" / "model.safetensors"]
            h = config.resolution // 8
            pipe.runtime = make_runtime(pipe.vae, pipe.generator, files, probe, (4, h, h), runtime)
        return pipe

    def _probe_condition(self) -> dict[str, torch.Tensor] | None:
        """A condition of batch 2 to check an exported generator on; ``None``: this pipeline runs on torch."""
        return None

    @classmethod
    def _assemble(cls, folder: Path, vae, generator, config):
        return cls(vae, generator, config)

    # -- stages ----------------------------------------------------------------------------------------------
    def _noise(self, seed: int, count: int = 1) -> torch.Tensor:
        """``(count, 4, h, w)`` noise from one seed; its first row is the noise of ``count = 1``."""
        h = self.config.resolution // 8
        return flow.noise_like((count, 4, h, h), seed)

    @torch.no_grad()
    def _sample(self, noise: torch.Tensor, cond: dict, uncond: dict | None, steps: int | None,
                mask: torch.Tensor | None = None, reference: torch.Tensor | None = None) -> torch.Tensor:
        c = self.config
        guidance = c.guidance if uncond is not None else 1.0
        with torch_threads(self.network_threads):
            return flow.sample(self.runtime.velocity, noise, steps or c.steps, c.method, cond=cond, uncond=uncond,
                               guidance=guidance, mask=mask, reference=reference)

    @torch.no_grad()
    def encode(self, gi: GeometryImage) -> torch.Tensor:
        """``(1, 4, h, w)`` the normalised latent (posterior mean) of a geometry image, in this pipeline's
        position frame: the inverse of the decoding, e.g. for ``DrapePipeline(latent=...)``."""
        c = self.config
        x = np.concatenate([self._to_frame(gi.position), gi.tsdf[None] / gi.meta.truncation])
        mean = self.vae.encode(torch.from_numpy(x.astype(np.float32))[None]).mean
        shift = torch.tensor(c.latent_shift, dtype=mean.dtype).view(1, -1, 1, 1)
        scale = torch.tensor(c.latent_scale, dtype=mean.dtype).view(1, -1, 1, 1)
        return (mean - shift) / scale

    @torch.no_grad()
    def _decode(self, z: torch.Tensor) -> torch.Tensor:
        c = self.config
        shift = torch.tensor(c.latent_shift, dtype=z.dtype).view(1, -1, 1, 1)
        scale = torch.tensor(c.latent_scale, dtype=z.dtype).view(1, -1, 1, 1)
        with torch_threads(self.network_threads):
            return self.runtime.decode(z * scale + shift)[0]

    def _positions(self, x: torch.Tensor) -> np.ndarray:
        c = self.config
        center = np.asarray(c.frame_center, dtype=np.float32)[:, None, None]
        return x[:3].numpy().astype(np.float32) * np.float32(c.frame_scale) + center

    def _to_frame(self, p_3rr: np.ndarray) -> np.ndarray:
        """Metres ``(3, R, R)`` -> the VAE's position frame: the inverse of :meth:`_positions`."""
        c = self.config
        center = np.asarray(c.frame_center, dtype=np.float32)[:, None, None]
        return ((p_3rr - center) / np.float32(c.frame_scale)).astype(np.float32)

    def _meta(self, layout: Layout | None, seams: tuple[dict, ...], source: str) -> GIMeta:
        c = self.config
        charts = layout.charts if layout is not None else ()
        return GIMeta(resolution=c.resolution, base_resolution=c.base_resolution, truncation=c.truncation,
                      tsdf_method="exact", px_per_uv=layout.px_per_uv if layout else 1.0,
                      padding=layout.padding if layout else 0.0, fill_ratio=layout.fill_ratio if layout else 0.0,
                      charts=charts, seams=seams, center=tuple(c.frame_center), scale=float(c.frame_scale),
                      source=source)


def _timed(timings: dict[str, float], stage: str, t0: float) -> float:
    now = time.perf_counter()
    timings[stage] = timings.get(stage, 0.0) + now - t0
    return now


def _free_garment(pipe: _Pipeline, z: torch.Tensor, timings: dict[str, float], t0: float,
                  weld_tolerance: float, source: str) -> GarmentResult:
    """Decode the latent of a garment that has no pattern: its charts are the TSDF's connected components.

    ``t0`` is when the whole call started (for ``timings["total"]``).
    """
    from scipy import ndimage

    from diffgi.charts import ChartPlacement

    t = time.perf_counter()
    x = pipe._decode(z)
    t = _timed(timings, "decode", t)
    tsdf = (x[3].clamp(-1, 1) * pipe.config.truncation).numpy().astype(np.float32)
    comp, n = ndimage.label(tsdf > 0)
    charts = tuple(ChartPlacement(f"chart_{k}", (0.0, 0.0), (1.0, 1.0), 0, (0.0, 0.0)) for k in range(n))
    meta = replace(pipe._meta(None, (), source), charts=charts)
    gi = GeometryImage(pipe._positions(x), tsdf, (comp - 1).astype(np.int32), meta)
    dms = extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position), torch.from_numpy(gi.chart))
    if len(dms.faces_f3) == 0:
        raise ValueError("the generated garment has no surface; try another seed or more steps")
    mesh = dms.to_uvmesh(meta.chart_names)
    t = _timed(timings, "dms", t)
    if weld_tolerance > 0:
        from diffgi.seams import weld_by_proximity

        mesh, _ = weld_by_proximity(mesh, weld_tolerance)
    _timed(timings, "weld", t)
    timings["total"] = time.perf_counter() - t0
    return GarmentResult(mesh, gi, z, None, timings)


class LabelPipeline(_Pipeline):
    """A garment family name -> a garment, with classifier-free guidance."""

    default_folder = "label"

    @staticmethod
    def _generator_class():
        from diffgi.models.dit import LabelDiT

        return LabelDiT

    def __call__(self, label: str, seed: int = 0, steps: int | None = None, guidance: float | None = None,
                 weld_tolerance: float = 0.004) -> GarmentResult:
        """Generate one garment of class ``label``.

        Raises:
            ValueError: a label the model does not know (the message lists the known ones).
        """
        from diffgi.models.conditioning import LabelVocabulary

        vocab = LabelVocabulary(self.config.labels)
        index = vocab.index(label)
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        cond = {"labels": torch.tensor([index])}
        uncond = {"labels": torch.tensor([vocab.null_index])}
        pipe = self if guidance is None else _with(self, guidance=guidance)
        z = pipe._sample(self._noise(seed), cond, uncond if pipe.config.guidance != 1.0 else None, steps)
        _timed(timings, "sampling", t0)
        return _free_garment(self, z, timings, t0, weld_tolerance, f"label:{label}")


class ImagePipeline(_Pipeline):
    """A front-view normal map (``(H, W, 3)`` uint8) -> a garment, through DINOv2 tokens."""

    default_folder = "image"

    def __init__(self, vae: DiffGIVAE, generator: torch.nn.Module, config: PipelineConfig, encoder) -> None:
        super().__init__(vae, generator, config)
        self.encoder = encoder

    @staticmethod
    def _generator_class():
        from diffgi.models.dit import ImageDiT

        return ImageDiT

    def _save_extra(self, folder: Path) -> None:
        self.encoder.model.save_pretrained(str(folder / "dino"), safe_serialization=True)

    @classmethod
    def _assemble(cls, folder: Path, vae, generator, config):
        from diffgi.models.conditioning import DinoEncoder

        return cls(vae, generator, config, DinoEncoder.from_pretrained(folder / "dino"))

    def __call__(self, image: np.ndarray, seed: int = 0, steps: int | None = None, guidance: float | None = None,
                 weld_tolerance: float = 0.004) -> GarmentResult:
        """Generate the garment seen in ``image``.

        Raises:
            ValueError: an image of the wrong shape, dtype or mode.
        """
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an (H, W, 3) uint8 RGB normal map, got {image.shape} {image.dtype}")
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        with torch.no_grad():
            tokens = self.encoder.encode(image[None])
        pipe = self if guidance is None else _with(self, guidance=guidance)
        uncond = {"tokens": torch.zeros_like(tokens)} if pipe.config.guidance != 1.0 else None
        z = pipe._sample(self._noise(seed), {"tokens": tokens}, uncond, steps)
        _timed(timings, "sampling", t0)
        return _free_garment(self, z, timings, t0, weld_tolerance, "image")


def _with(pipe: _Pipeline, **changes) -> _Pipeline:
    """A shallow copy of a pipeline with some sampler settings changed."""
    import copy

    other = copy.copy(pipe)
    other.config = replace(pipe.config, **changes)
    return other


@dataclass(frozen=True)
class Edit:
    """A local edit: re-drape only the changed panels of a previous result, the rest held to its latent."""

    previous: GarmentResult
    panels: tuple[str, ...]


class DrapePipeline(_Pipeline):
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
        from diffgi.garment.layout import chart_map, pattern_layout, pattern_tsdf, placement_map
        from diffgi.models.conditioning import pattern_condition

        if not pattern.panels:
            raise ValueError("the pattern has no panels; draw or load one first")
        c = self.config
        layout = layout or pattern_layout(pattern, c.base_resolution)
        tsdf = pattern_tsdf(pattern, layout, c.resolution, c.truncation)
        chart = np.where(tsdf > 0, chart_map(pattern, layout, c.resolution), -1).astype(np.int32)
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
                 ensemble: int | None = None, smooth: int | None = None) -> GarmentResult:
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

        Raises:
            ValueError: an empty or degenerate pattern, a latent of the wrong shape or layout, a
                negative ``relax`` or ``smooth``, or an ``ensemble`` below 1.
        """
        from diffgi.garment.layout import keep_layout, seams_meta

        relax = self.config.relax if relax is None else relax
        if relax < 0:
            raise ValueError(f"relax must be >= 0 steps, got {relax}")
        k = self.config.ensemble if ensemble is None else int(ensemble)
        if k < 1:
            raise ValueError(f"ensemble must be >= 1 sample, got {ensemble}")
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        if latent is not None:
            z, given = latent
            h = self.config.resolution // 8
            if tuple(z.shape) != (1, 4, h, h):
                raise ValueError(f"the latent is {tuple(z.shape)}; this pipeline decodes (1, 4, {h}, {h})")
            if [c.name for c in given.charts] != pattern.panel_names:
                raise ValueError(f"the latent's layout has the charts {[c.name for c in given.charts]}, not the "
                                 f"pattern's panels {pattern.panel_names}")
            cond, tsdf, chart, layout = self.condition(pattern, given)
            t = _timed(timings, "condition", t0)
        else:
            kept = keep_layout(edit.previous.layout, pattern) if edit is not None and edit.previous.layout else None
            cond, tsdf, chart, layout = self.condition(pattern, kept)
            noise = self._noise(seed, k)
            mask = reference = None
            if kept is not None:  # the edit fits in the previous layout: hold everything but the edited panels
                names = pattern.panel_names
                mask = self.edit_mask([chart, edit.previous.gi.chart],
                                      [names.index(p) for p in edit.panels if p in names])
                reference = edit.previous.latent
            t = _timed(timings, "condition", t0)
            z = self._sample(noise, {"occupancy": cond.expand(k, -1, -1, -1)}, None, steps,
                             None if mask is None else mask.expand(k, -1, -1, -1),
                             None if reference is None else reference.expand(k, -1, -1, -1))
            if k > 1:  # the mean of the samples: the drape is one garment, not a distribution of them
                z = z.mean(0, keepdim=True)
                if mask is not None:  # held cells stay the previous latent bit for bit
                    z = torch.where(mask == 0, reference, z)
        t = _timed(timings, "sampling", t)
        x = self._decode(z)
        t = _timed(timings, "decode", t)
        pos = self._positions(x)
        if not exact_boundary:
            tsdf = (x[3].clamp(-1, 1) * self.config.truncation).numpy().astype(np.float32)
            chart = nearest_chart(chart, tsdf)
        gi = GeometryImage(pos, tsdf.astype(np.float32), chart, self._meta(layout, seams_meta(pattern), pattern.name))
        t = _timed(timings, "decode", t)
        plan = self._plan(pattern, layout, gi, weld) if exact_boundary else mesh_plan(pattern, layout, gi, weld)
        t = _timed(timings, "dms", t)
        flat = gi.position.reshape(3, -1).T.astype(np.float64)  # (R R, 3)
        mesh = replace(plan.mesh, verts_v3=np.asarray(plan.blend @ flat))
        gap = plan.weld.gaps(np.asarray(plan.dms_blend @ flat)) if plan.weld is not None else np.zeros((0, 2))
        t = _timed(timings, "weld", t)
        c = self.config
        smooth = c.smooth if smooth is None else smooth
        if smooth < 0:
            raise ValueError(f"smooth must be >= 0 iterations, got {smooth}")
        finish = (self._kept("_finishes", (pattern, layout, weld, c.relax_anchor, c.relax_inner),
                             lambda: Finish(plan.mesh, c.relax_anchor, c.relax_inner))
                  if exact_boundary else Finish(plan.mesh, c.relax_anchor, c.relax_inner))
        starts = None
        if collide and c.push_out == "start":
            from diffgi.garment.layout import mesh_placement

            starts = (self._kept("_starts", (pattern, layout, weld), lambda: mesh_placement(pattern, plan.mesh))
                      if exact_boundary else mesh_placement(pattern, plan.mesh))
        verts, moved_any = finish(mesh.verts_v3, smooth, relax, c.relax_rounds, self.collider if collide else None,
                                  self.clearance, timings, starts)
        mesh = replace(mesh, verts_v3=verts)
        pushed = int(moved_any.sum())
        timings["total"] = time.perf_counter() - t0
        return GarmentResult(mesh, gi, z, layout, timings, gap[:, 1] if len(gap) else np.zeros(0), pushed)

    clearance: float = 0.003  # metres between the body and a pushed-out vertex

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

    def _plan(self, pattern, layout: Layout, gi: GeometryImage, weld: bool) -> MeshPlan:
        """The mesh plan of a pattern in a layout, made once and kept for the last few patterns."""
        return self._kept("_plans", (pattern, layout, weld), lambda: mesh_plan(pattern, layout, gi, weld))

    def _kept(self, store: str, key: tuple, make, size: int = 4):
        """``make()`` once per key, kept in the pipeline's ``store`` for the last ``size`` keys."""
        kept = self.__dict__.setdefault(store, {})
        if key not in kept:
            if len(kept) >= size:
                kept.pop(next(iter(kept)))
            kept[key] = make()
        return kept[key]

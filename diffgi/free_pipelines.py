"""Pipelines of garments that have no sewing pattern: a family name or a front image -> a garment.

- :class:`LabelPipeline`: a garment family name -> a garment (label DiT, classifier-free guidance).
- :class:`ImagePipeline`: a front view -> a garment (image DiT on its own encoder's tokens, or a DINOv2's).

Their charts are the decoded TSDF's connected components (:func:`_free_garment`), named after the panels of the
garment's class where the folder has a panel atlas (:mod:`diffgi.panel_names`); edges that meet are welded by
proximity; with ``smooth`` and ``relax`` in ``pipeline.json`` the mesh is then smoothed and relaxed toward its
canvas's edge lengths (:mod:`diffgi.free_finish`). A sample is a garment (:meth:`_FreePipeline.is_garment`) when it is
whole (:mod:`diffgi.wholeness`) and, where the folder has garment regions (``regions.safetensors``), lies where the
cloth of its class lies (:mod:`diffgi.garment_regions`); with ``tries`` a call keeps the first such sample.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from diffgi.dms import extract
from diffgi.garment_regions import GarmentRegions, RegionFit
from diffgi.geometry_image import GeometryImage
from diffgi.models.vae import DiffGIVAE
from diffgi.panel_names import ATLAS, PanelAtlas
from diffgi.pipeline_base import _Pipeline, _timed, _with
from diffgi.pipeline_config import GarmentResult, PipelineConfig

SPECK_SHARE = 0.01  # charts of fewer pixels than this share are specks (diffgi.wholeness), never named as panels


def _chart_names(pipe: _FreePipeline, positions_3rr: np.ndarray, chart_rr: np.ndarray, count: int,
                 label: str | None) -> tuple[list[str], str | None]:
    """Names of the ``count`` charts (:mod:`diffgi.panel_names`: the panels of ``label``'s class, or of the class
    that fits best when ``label`` is ``None``; specks, charts of under 1% of the pixels, keep plain names) and that
    class (``None`` without an atlas)."""
    from diffgi.panel_names import chart_centers

    names = [f"chart_{k}" for k in range(count)]
    if pipe.atlas is None or count == 0:
        return names, None
    centers, shares = chart_centers(positions_3rr, chart_rr, count)
    big = np.nonzero(shares >= SPECK_SHARE)[0]
    label = label if label is not None else pipe.atlas.best_class(centers[big], shares[big])
    if label is None:
        return names, None
    for k, name in zip(big, pipe.atlas.names(label, centers[big]), strict=True):
        names[k] = name if not name.startswith("chart_") else f"chart_{k}"
    return names, label


def _free_garment(pipe: _FreePipeline, z: torch.Tensor, timings: dict[str, float], t0: float,
                  weld_tolerance: float, source: str, label: str | None = None) -> GarmentResult:
    """Decode the latent of a garment that has no pattern: its charts are the TSDF's connected components, named
    after the panels of ``label``'s class (or the best-fitting class) where the pipeline has a panel atlas.

    ``t0`` is when the whole call started (for ``timings["total"]``).
    """
    from scipy import ndimage

    from diffgi.charts import ChartPlacement

    t = time.perf_counter()
    x = pipe._decode(z)
    t = _timed(timings, "decode", t)
    tsdf = (x[3].clamp(-1, 1) * pipe.config.truncation).numpy().astype(np.float32)
    comp, n = ndimage.label(tsdf > 0)
    positions = pipe._positions(x)
    names, found = _chart_names(pipe, positions, comp - 1, n, label)
    if label is None and found is not None:
        source = f"{source} (panels of {found})"
    charts = tuple(ChartPlacement(name, (0.0, 0.0), (1.0, 1.0), 0, (0.0, 0.0)) for name in names)
    meta = replace(pipe._meta(None, (), source), charts=charts)
    gi = GeometryImage(positions, tsdf, (comp - 1).astype(np.int32), meta)
    dms = extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position), torch.from_numpy(gi.chart))
    if len(dms.faces_f3) == 0:
        raise ValueError("the generated garment has no surface; try another seed or more steps")
    mesh = dms.to_uvmesh(meta.chart_names)
    t = _timed(timings, "dms", t)
    if weld_tolerance > 0:
        from diffgi.seams import weld_by_proximity

        mesh, _ = weld_by_proximity(mesh, weld_tolerance)
    _timed(timings, "weld", t)
    c = pipe.config
    if c.smooth > 0 or c.relax > 0:  # the canvas's texel density as the rest shape (diffgi.free_finish)
        from diffgi.free_finish import finish_free

        mesh = finish_free(mesh, c.smooth, c.relax, c.relax_anchor, c.relax_inner, timings)
    timings["total"] = time.perf_counter() - t0
    return GarmentResult(mesh, gi, z, None, timings, garment_class=label if label is not None else found)


def region_fit(result: GarmentResult, regions: GarmentRegions | None) -> RegionFit | None:
    """How a result's surface fits the regions of its class (:meth:`GarmentRegions.fit_of_class`); ``None`` without
    regions, without a class or for a class the regions do not hold."""
    if regions is None:
        return None
    return regions.fit_of_class(result.garment_class, result.mesh.verts_v3, result.mesh.faces_f3)


def garment_faults(result: GarmentResult, regions: GarmentRegions | None = None) -> list[str]:
    """What keeps a result from being a whole garment of its class, in words a designer reads (empty: none): the
    wholeness tests (:meth:`diffgi.wholeness.Wholeness.faults`), then the fit to the class's regions
    (:func:`region_fit`). A result that was checked already (its ``faults``, as tries leave it) keeps its."""
    from diffgi.wholeness import wholeness_of

    if result.faults is not None:
        return list(result.faults)
    if len(result.mesh.faces_f3) == 0:
        return ["no surface"]
    out = wholeness_of(result.mesh).faults()
    fit = region_fit(result, regions)
    if fit is not None and not fit.fits:
        plural = fit.label.endswith("s") and not fit.label.endswith("ss")  # trousers; a dress, a skirt
        noun = fit.label if plural else f"a {fit.label}"
        whose = f"{noun}'" if plural else f"{noun}'s"
        out.append(f"not shaped like {noun} ({fit.outside:.0%} of the cloth where {whose} never lies, "
                   f"{fit.missed:.0%} of where it always lies bare)")
    return out


class _FreePipeline(_Pipeline):
    """A pipeline of garments without a pattern: the panel atlas (``panels.json``) that names their charts and the
    garment regions (``regions.safetensors``) that their shapes are checked against."""

    atlas: PanelAtlas | None = None
    regions: GarmentRegions | None = None

    def _save_extra(self, folder: Path) -> None:
        if self.atlas is not None:
            from diffgi.atomic import write_text_atomic

            write_text_atomic(folder / ATLAS, self.atlas.to_json())
        if self.regions is not None:
            self.regions.save(folder)

    @classmethod
    def _assemble(cls, folder: Path, vae, generator, config):
        """The pipeline of a folder's parts, with the folder's panel atlas and garment regions where it has them (a
        bad ``panels.json`` or ``regions.safetensors`` raises ValueError)."""
        pipe = cls._parts(folder, vae, generator, config)
        pipe.atlas = PanelAtlas.load(folder)
        pipe.regions = GarmentRegions.load(folder)
        return pipe

    def fit_of(self, result: GarmentResult) -> RegionFit | None:
        """How a result's surface fits the regions of its class (:func:`region_fit` with this folder's regions)."""
        return region_fit(result, self.regions)

    def faults(self, result: GarmentResult) -> list[str]:
        """What keeps a result from being a whole garment of its class (:func:`garment_faults`; empty: none)."""
        return garment_faults(result, self.regions)

    def verdict(self, result: GarmentResult) -> str:
        """A few words for a picture's title: ``"whole garment"`` or what is wrong (:meth:`faults`, shortened)."""
        faults = self.faults(result)
        return "; ".join(f.split(" (")[0] for f in faults) if faults else "whole garment"

    def is_garment(self, result: GarmentResult) -> bool:
        """Whole (:attr:`~diffgi.wholeness.Wholeness.whole`) and, where it can be checked, fitting its class's
        regions (:meth:`fit_of`): no :meth:`faults`."""
        return not self.faults(result)

    @classmethod
    def _parts(cls, folder: Path, vae, generator, config):
        return cls(vae, generator, config)

    def _first_whole(self, make: Callable[[int], GarmentResult], seed: int, tries: int | None) -> GarmentResult:
        """``make(seed)``, or with ``tries`` (default the config's) above one the first result of seeds
        ``seed, seed + 1, ...`` that is a garment (:meth:`is_garment`), else ``make(seed)``'s; its source says which
        try it was and ``timings["tries"]`` how many were drawn."""
        tries = self.config.tries if tries is None else int(tries)
        if tries < 1:
            raise ValueError(f"tries must be at least 1 sample, got {tries}")
        if tries == 1:
            return make(seed)
        def checked(r: GarmentResult) -> GarmentResult:  # the result with its faults, found once
            return replace(r, faults=tuple(self.faults(r)))

        t0 = time.perf_counter()
        k, first = 0, checked(make(seed))
        result = first
        while result.faults and k + 1 < tries:
            k += 1
            result = checked(make(seed + k))
        whole = not result.faults
        if not whole:  # none was: the sample of the seed asked for
            result = first
        meta = result.gi.meta
        note = f"seed {seed + k}, try {k + 1} of {tries}" if whole else f"seed {seed}, none of {tries} whole"
        gi = replace(result.gi, meta=replace(meta, source=f"{meta.source} ({note})"))
        return replace(result, gi=gi, timings={**result.timings, "tries": float(k + 1),
                                               "total": time.perf_counter() - t0})


class LabelPipeline(_FreePipeline):
    """A garment family name -> a garment, with classifier-free guidance."""

    default_folder = "label"

    @staticmethod
    def _generator_class():
        from diffgi.models.dit import LabelDiT

        return LabelDiT

    def __call__(self, label: str, seed: int = 0, steps: int | None = None, guidance: float | None = None,
                 weld_tolerance: float = 0.004, tries: int | None = None) -> GarmentResult:
        """Generate one garment of class ``label`` (the first of ``tries`` seeds that is a whole garment, see
        :meth:`_first_whole`).

        Raises:
            ValueError: a label the model does not know or was not trained on (the message lists the known ones).
        """
        from diffgi.models.conditioning import LabelVocabulary

        self.config.check_label(label)
        vocab = LabelVocabulary(self.config.labels)
        index = vocab.index(label)
        cond = {"labels": torch.tensor([index])}
        uncond = {"labels": torch.tensor([vocab.null_index])}
        pipe = self if guidance is None else _with(self, guidance=guidance)

        def make(s: int) -> GarmentResult:
            t0 = time.perf_counter()
            timings: dict[str, float] = {}
            z = pipe._sample(self._noise(s), cond, uncond if pipe.config.guidance != 1.0 else None, steps)
            _timed(timings, "sampling", t0)
            return _free_garment(self, z, timings, t0, weld_tolerance, f"label:{label}", label)

        return self._first_whole(make, seed, tries)


class ImagePipeline(_FreePipeline):
    """A front view (``(H, W, 3)`` uint8: a normal map, or a photo-like render in the same view) -> a garment.

    The image DiT's condition tokens come from its own image encoder (:class:`~diffgi.models.image_encoder.
    ConvImageEncoder`, trained with it; the shipped weights) or from a frozen DINOv2 kept in the folder's ``dino/``
    (``encoder``).
    """

    default_folder = "image"

    def __init__(self, vae: DiffGIVAE, generator: torch.nn.Module, config: PipelineConfig, encoder=None) -> None:
        """``encoder``: a :class:`~diffgi.models.conditioning.DinoEncoder`, or ``None`` for a generator with its
        own image encoder.

        Raises:
            ValueError: neither (or both) an encoder and a generator with its own.
        """
        super().__init__(vae, generator, config)
        own = getattr(generator, "encoder", None) is not None
        if own == (encoder is not None):
            raise ValueError("an image pipeline needs either a DINOv2 encoder or a generator with its own image "
                             "encoder, not both or neither")
        self.encoder = encoder

    @staticmethod
    def _generator_class():
        from diffgi.models.dit import ImageDiT

        return ImageDiT

    def _save_extra(self, folder: Path) -> None:
        super()._save_extra(folder)
        if self.encoder is not None:
            self.encoder.model.save_pretrained(str(folder / "dino"), safe_serialization=True)

    @classmethod
    def _parts(cls, folder: Path, vae, generator, config):
        if generator.encoder is not None:
            return cls(vae, generator, config)
        from diffgi.models.conditioning import DinoEncoder

        return cls(vae, generator, config, DinoEncoder.from_pretrained(folder / "dino"))

    @property
    def image_size(self) -> int:
        """The side (pixels) its encoder resizes images to: the size it was trained on."""
        return int(self.encoder.image_size if self.encoder is not None else self.generator.encoder.image_size)

    def tokens(self, image: np.ndarray) -> torch.Tensor:
        """The condition tokens ``(1, N, C)`` of one ``(H, W, 3)`` uint8 front view."""
        with torch.no_grad():
            if self.encoder is not None:
                return self.encoder.encode(image[None])
            return self.generator.encode_images(image[None])

    def __call__(self, image: np.ndarray, seed: int = 0, steps: int | None = None, guidance: float | None = None,
                 weld_tolerance: float = 0.004, tries: int | None = None) -> GarmentResult:
        """Generate the garment seen in ``image`` (the first of ``tries`` seeds that is a whole garment, see
        :meth:`_first_whole`).

        Raises:
            ValueError: an image of the wrong shape, dtype or mode.
        """
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
        tokens = self.tokens(image)
        pipe = self if guidance is None else _with(self, guidance=guidance)
        uncond = {"tokens": torch.zeros_like(tokens)} if pipe.config.guidance != 1.0 else None

        def make(s: int) -> GarmentResult:
            t0 = time.perf_counter()
            timings: dict[str, float] = {}
            z = pipe._sample(self._noise(s), {"tokens": tokens}, uncond, steps)
            _timed(timings, "sampling", t0)
            return _free_garment(self, z, timings, t0, weld_tolerance, "image")

        return self._first_whole(make, seed, tries)

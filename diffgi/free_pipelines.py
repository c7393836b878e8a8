"""Pipelines of garments that have no sewing pattern: a family name or a front image -> a garment.

- :class:`LabelPipeline`: a garment family name -> a garment (label DiT, classifier-free guidance).
- :class:`ImagePipeline`: a front-view normal map -> a garment (image DiT on DINOv2 tokens).

Their charts are the decoded TSDF's connected components (:func:`_free_garment`); edges that meet are
welded by proximity.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from diffgi.dms import extract
from diffgi.geometry_image import GeometryImage
from diffgi.models.vae import DiffGIVAE
from diffgi.pipeline_base import _Pipeline, _timed, _with
from diffgi.pipeline_config import GarmentResult, PipelineConfig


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

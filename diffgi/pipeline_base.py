"""What every generation pipeline shares: the folder format, the sampler call and the decoding of a latent.

:class:`_Pipeline` is the base of :class:`~diffgi.pipeline.DrapePipeline`,
:class:`~diffgi.free_pipelines.LabelPipeline` and :class:`~diffgi.free_pipelines.ImagePipeline`.
A pipeline folder holds ``pipeline.json`` (task, sampler, latent statistics, labels, frame),
``vae/`` and ``generator/`` (``config.json`` + ``model.safetensors`` each) and, for images, ``dino/``.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from diffgi import flow
from diffgi.atomic import write_text_atomic
from diffgi.charts import Layout
from diffgi.geometry_image import GeometryImage, GIMeta
from diffgi.models.preview_decoder import PreviewDecoder
from diffgi.models.vae import DiffGIVAE
from diffgi.paths import default_weights
from diffgi.pipeline_config import CONFIG, PipelineConfig, read_config
from diffgi.runtime import Runtime, make_runtime, torch_threads

NO_PREVIEW = ("this pipeline folder has no preview decoder (pipeline.json's \"preview\"); drape without "
              "preview_decode, or add one (training/train_preview_decoder.py)")
NO_STUDENT = ("this pipeline folder has no student (pipeline.json's \"student\"); drape without student, or add "
              "one (training/train_student.py)")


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
        # a drape's quick decoder to half-resolution positions (diffgi.models.preview_decoder); None: none
        self.preview: PreviewDecoder | None = None
        # the generator's one-evaluation student (same class, training/train_student.py); None: none
        self.student: torch.nn.Module | None = None

    # -- folders ---------------------------------------------------------------------------------------------
    def save_pretrained(self, folder: str | os.PathLike[str], shared_vae: str | os.PathLike[str] | None = None,
                        generator_dtype: torch.dtype | None = None) -> None:
        """Write ``pipeline.json``, ``vae/`` and ``generator/``.

        Args:
            folder: the pipeline folder.
            shared_vae: write the VAE to this folder instead (e.g. one VAE beside several
                pipelines); ``pipeline.json`` records it relative to ``folder``.
            generator_dtype: store the generator's weights in this type (``torch.float16``: half the file; loading
                casts them back to float32).
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        vae_dir = Path(shared_vae) if shared_vae is not None else folder / "vae"
        self.vae.save_pretrained(vae_dir)
        self.config = replace(self.config, vae=Path(os.path.relpath(vae_dir, folder)).as_posix())
        self.generator.save_pretrained(folder / "generator", dtype=generator_dtype)
        if self.preview is not None:
            self.preview.save_pretrained(folder / "preview")
        has = self.student is not None
        if has:
            self.student.save_pretrained(folder / "student")
        self.config = replace(self.config, preview="preview" if self.preview is not None else "",
                              student="student" if has else "", use_student=self.config.use_student and has)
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
        files = [folder / config.vae / "model.safetensors", folder / "generator" / "model.safetensors"]
        if config.preview:
            pipe.preview = PreviewDecoder.from_pretrained(folder / config.preview).eval()
            pipe.preview.use_subpixel_upsampling()
            files.append(folder / config.preview / "model.safetensors")
        if config.student:
            pipe.student = cls._generator_class().from_pretrained(folder / config.student).eval()
            files.append(folder / config.student / "model.safetensors")
        probe = pipe._probe_condition()
        if probe is not None:
            h = config.resolution // 8
            pipe.runtime = make_runtime(pipe.vae, pipe.generator, files, probe, (4, h, h), runtime, pipe.preview,
                                        pipe.student)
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
    def _sample_student(self, cond: dict, mask: torch.Tensor | None = None,
                        reference: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, 4, h, w)`` the student's latents (:attr:`student`): one Euler step from zero noise, held cells
        (``mask == 0``) set to ``reference`` as in :func:`diffgi.flow.sample`.

        Raises:
            ValueError: this pipeline has no student.
        """
        if self.student is None:
            raise ValueError(NO_STUDENT)
        first = next(iter(cond.values()))
        h = self.config.resolution // 8
        zero = torch.zeros(first.shape[0], 4, h, h)
        with torch_threads(self.network_threads):
            return flow.sample(self.runtime.student or self.student, zero, 1, "euler", cond=cond, mask=mask,
                               reference=reference)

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

    def _raw(self, z: torch.Tensor) -> torch.Tensor:
        """A normalised latent in the VAE's own scale (what its decoder takes)."""
        c = self.config
        shift = torch.tensor(c.latent_shift, dtype=z.dtype).view(1, -1, 1, 1)
        scale = torch.tensor(c.latent_scale, dtype=z.dtype).view(1, -1, 1, 1)
        return z * scale + shift

    @torch.no_grad()
    def _decode(self, z: torch.Tensor) -> torch.Tensor:
        with torch_threads(self.network_threads):
            return self.runtime.decode(self._raw(z))[0]

    @torch.no_grad()
    def _decode_preview(self, z: torch.Tensor) -> torch.Tensor:
        """``(3, R / 2, R / 2)`` positions in the VAE's frame from the preview decoder (:attr:`preview`).

        Raises:
            ValueError: this pipeline has no preview decoder.
        """
        if self.preview is None:
            raise ValueError(NO_PREVIEW)
        with torch_threads(self.network_threads):
            return (self.runtime.decode_preview or self.preview)(self._raw(z))[0]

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


def _with(pipe: _Pipeline, **changes) -> _Pipeline:
    """A shallow copy of a pipeline with some sampler settings changed."""
    import copy

    other = copy.copy(pipe)
    other.config = replace(pipe.config, **changes)
    return other

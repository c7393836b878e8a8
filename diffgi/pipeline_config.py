"""What the pipelines read and give back: :class:`PipelineConfig` (``pipeline.json``) and :class:`GarmentResult`."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from diffgi.charts import Layout
from diffgi.geometry_image import BODY_FRAME, GeometryImage
from diffgi.mesh import UVMesh

if TYPE_CHECKING:  # this module reads pipeline.json without torch: the command line checks its input first
    import torch

CONFIG = "pipeline.json"
TASKS = ("occupancy", "label", "image")
CONDITIONS = ("tsdf", "occupancy", "tsdf+placement")  # the drape UNet's pattern maps (diffgi.models.conditioning)
PUSH_OUT = ("nearest", "start")  # diffgi.finish: BodyCollider.push_out, BodyCollider.push_out_toward the placement
COARSE_DECODE = ("full", "preview")  # a coarse-first finish starts from the decode averaged down, or the preview decode


@dataclass(frozen=True)
class PipelineConfig:
    """How a pipeline samples and decodes (stored as ``pipeline.json``)."""

    task: str
    steps: int = 4
    method: str = "euler"
    guidance: float = 1.0
    condition: str = "tsdf"  # occupancy task: one of CONDITIONS
    latent_shift: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    latent_scale: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    labels: tuple[str, ...] = ()
    untrained: tuple[str, ...] = ()  # label: classes of ``labels`` the generator never saw in training (refused)
    # label, image: draw up to this many samples (seeds seed, seed + 1, ...) and keep the first whole one
    # (diffgi.wholeness); the first when none is
    tries: int = 1
    resolution: int = 256
    base_resolution: int = 1024
    truncation: float = 15.0
    frame_center: tuple[float, float, float] = BODY_FRAME[0]
    frame_scale: float = BODY_FRAME[1]
    vae: str = "vae"  # the VAE folder, relative to the pipeline folder (pipelines may share one)
    preview: str = ""  # drape: the preview decoder's folder (diffgi.models.preview_decoder), relative; "": none
    # drape: the student's folder (training/train_student.py: the ensemble's mean latent in one evaluation); "": none
    student: str = ""
    # drape: take the latent from the student unless a call asks to sample (``student=False``); needs ``student``
    use_student: bool = False
    ensemble: int = 1  # drape: the latent is the mean of this many samples drawn from one seed (one batch)
    relax: int = 0  # drape: local-global steps of the isometric relax after welding (diffgi.relax; 0: none)
    relax_anchor: float = 1e-3  # drape: the relax's pull toward the decoded positions
    relax_inner: int = 10  # drape: conjugate-gradient iterations per relax step
    relax_rounds: int = 1  # drape: the relax steps split into this many rounds, each followed by the push-out
    smooth: int = 0  # drape: Taubin smoothing iterations before the relax (diffgi.smooth; 0: none)
    # drape: run the finish (smoothing, relax, push-outs) first on the mesh planned at resolution / finish_coarsen,
    # add its displacement (bilinearly upsampled) to the full mesh, then finish that with fine_relax steps in
    # fine_rounds rounds after fine_smooth Taubin iterations (1: the whole finish on the full mesh)
    finish_coarsen: int = 1
    fine_relax: int = 0
    fine_rounds: int = 1
    fine_smooth: int = 0
    fine_inner: int = 0  # conjugate-gradient iterations per fine relax step (0: relax_inner)
    push_out: str = "nearest"  # drape: out of the body to the nearest surface, or back toward the placement ("start")
    fine_push_out: str = ""  # drape: the push-out of a coarse-first finish's fine rounds ("": push_out)
    # drape: the positions a coarse-first finish starts from: the full decode averaged down to its mesh ("full"), or
    # the preview decoder's ("preview", needs ``preview``), the full decode then running beside the coarse finish
    coarse_decode: str = "full"

    def __post_init__(self) -> None:
        if self.method not in ("euler", "heun"):
            raise ValueError(f"unknown sampler method {self.method!r}; choose euler or heun")
        if self.task not in TASKS:
            raise ValueError(f"unknown pipeline task {self.task!r}; choose {', '.join(TASKS)}")
        if self.steps < 1:
            raise ValueError(f"steps must be at least 1, got {self.steps}")
        if self.tries < 1:
            raise ValueError(f"tries must be at least 1 sample, got {self.tries}")
        if self.ensemble < 1:
            raise ValueError(f"ensemble must be at least 1 sample, got {self.ensemble}")
        if self.relax < 0 or not self.relax_anchor > 0:
            raise ValueError(f"relax must be >= 0 steps and relax_anchor > 0, got {self.relax} and {self.relax_anchor}")
        if self.relax_inner < 1 or self.relax_rounds < 1 or self.smooth < 0:
            raise ValueError(f"relax_inner and relax_rounds must be >= 1 and smooth >= 0, got {self.relax_inner}, "
                             f"{self.relax_rounds} and {self.smooth}")
        if self.finish_coarsen < 1 or self.finish_coarsen & (self.finish_coarsen - 1) or self.fine_relax < 0 \
                or self.fine_rounds < 1 or self.fine_smooth < 0 or self.fine_inner < 0:
            raise ValueError(f"finish_coarsen must be a power of two, fine_relax, fine_smooth and fine_inner >= 0 and "
                             f"fine_rounds >= 1, got {self.finish_coarsen}, {self.fine_relax}, {self.fine_smooth}, "
                             f"{self.fine_inner} and {self.fine_rounds}")
        if self.push_out not in PUSH_OUT:
            raise ValueError(f"push_out {self.push_out!r}: choose {', '.join(PUSH_OUT)}")
        if self.fine_push_out and self.fine_push_out not in PUSH_OUT:
            raise ValueError(f"fine_push_out {self.fine_push_out!r}: choose {', '.join(PUSH_OUT)} (or \"\" for "
                             f"push_out's)")
        if self.coarse_decode not in COARSE_DECODE:
            raise ValueError(f"coarse_decode {self.coarse_decode!r}: choose {', '.join(COARSE_DECODE)}")
        if self.coarse_decode == "preview" and not self.preview:
            raise ValueError("coarse_decode \"preview\" needs a preview decoder folder (\"preview\")")
        if self.condition not in CONDITIONS:
            raise ValueError(f"condition {self.condition!r}: choose {', '.join(CONDITIONS)}")
        if self.use_student and not self.student:
            raise ValueError("use_student needs a student folder (\"student\")")
        if not set(self.untrained) <= set(self.labels):
            raise ValueError(f"untrained labels {sorted(set(self.untrained) - set(self.labels))} are not in labels")

    @classmethod
    def from_json(cls, text: str, source: str = "pipeline.json") -> PipelineConfig:
        """Parse and check ``pipeline.json``: every entry of the right type and within bounds.

        Raises:
            ValueError: not a JSON object, an unknown entry, or an entry of the wrong type or out of bounds (named,
                with ``source``).
        """
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise ValueError(f"{source}: not valid JSON ({exc})") from exc
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a JSON object, got {type(d).__name__}")
        d.pop("pipeline", None)
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise ValueError(f"{source}: unknown entries {unknown}")
        try:
            values = {k: _checked(k, v) for k, v in d.items()}
            return cls(**values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from exc

    def check_label(self, name: str) -> None:
        """ValueError naming the known labels if ``name`` is not one of this pipeline's classes."""
        known = [x for x in self.labels if x not in self.untrained]
        if name in self.untrained:
            raise ValueError(f"the label model was not trained on {name!r} (held out); choose one of "
                             f"{', '.join(known)}")
        if name not in self.labels:
            raise ValueError(f"unknown label {name!r}; known labels: {', '.join(known)}")


def read_config(folder: str | os.PathLike[str], kind: str) -> PipelineConfig:
    """The checked ``pipeline.json`` of the pipeline folder ``folder``, which must hold a ``kind`` pipeline
    (e.g. ``"DrapePipeline"``). Reads no weights and imports no torch.

    Raises:
        FileNotFoundError: no ``pipeline.json`` in ``folder``.
        ValueError: an unreadable config, or a folder of another pipeline.
    """
    folder = Path(folder)
    path = folder / CONFIG
    if not path.is_file():
        raise FileNotFoundError(f"{folder}: no {CONFIG}; not a pipeline folder")
    try:
        text = path.read_text(encoding="utf-8")
        d = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: not a readable pipeline config ({exc})") from exc
    got = d.get("pipeline") if isinstance(d, dict) else None
    if got != kind:
        raise ValueError(f"{folder}: a {str(got)[:40]!r} folder, but a {kind} was asked for")
    return PipelineConfig.from_json(text, str(path))


_INT_RANGE = {"steps": (1, 1000), "tries": (1, 100), "resolution": (16, 4096), "base_resolution": (16, 16384),
              "ensemble": (1, 256), "relax": (0, 10_000), "relax_inner": (1, 1000), "relax_rounds": (1, 100),
              "smooth": (0, 1000),
              "finish_coarsen": (1, 16), "fine_relax": (0, 10_000), "fine_rounds": (1, 100),
              "fine_smooth": (0, 1000), "fine_inner": (0, 1000)}
_FLOAT_RANGE = {"guidance": (0.0, 1000.0), "truncation": (1e-3, 1e4), "frame_scale": (1e-6, 1e6),
                "relax_anchor": (1e-12, 1e6)}
_VECTORS = {"latent_shift": 4, "latent_scale": 4, "frame_center": 3}


def _checked(key: str, v):
    """A ``pipeline.json`` entry as the config holds it, or ``ValueError`` saying what is wrong."""
    def number(x, lo: float, hi: float, what: str) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or not lo <= x <= hi:
            raise ValueError(f"{what} must be a number in [{lo:g}, {hi:g}], got {str(x)[:40]}")
        return float(x)

    if key in _INT_RANGE:
        lo, hi = _INT_RANGE[key]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ValueError(f"{key} must be a whole number in [{lo}, {hi}], got {str(v)[:40]}")
        return v
    if key in _FLOAT_RANGE:
        return number(v, *_FLOAT_RANGE[key], key)
    if key in _VECTORS:
        n = _VECTORS[key]
        if not isinstance(v, list) or len(v) != n:
            raise ValueError(f"{key} must be a list of {n} numbers, got {str(v)[:40]}")
        return tuple(number(x, -1e6, 1e6, key) for x in v)
    if key == "use_student":
        if not isinstance(v, bool):
            raise ValueError(f"use_student must be true or false, got {str(v)[:40]}")
        return v
    if key in ("labels", "untrained"):
        if not isinstance(v, list) or len(v) > 10_000 or not all(isinstance(x, str) for x in v):
            raise ValueError(f"{key} must be a list of names, got {str(v)[:40]}")
        return tuple(v)
    if key in ("vae", "preview", "student"):
        if key != "vae" and v == "":
            return v
        if not isinstance(v, str) or not v or os.path.isabs(v) or os.path.normpath(v).startswith(("../..", "..\\..")):
            raise ValueError(f"{key} must be a folder inside the pipeline folder or beside it, got {str(v)[:60]!r}")
        return v
    if not isinstance(v, str):
        raise ValueError(f"{key} must be a string, got {str(v)[:40]}")
    return v


@dataclass
class GarmentResult:
    """A generated garment.

    Attributes:
        mesh: the garment (metres, Y up), one group per panel; UVs are pattern
            centimetres for a drape, canvas ``[0, 1]`` otherwise.
        gi: the decoded geometry image (positions in metres).
        latent: ``(1, 4, h, w)`` the normalised latent (for local edits).
        layout: the chart layout the garment was made in.
        timings: seconds per stage (``sampling``, ``decode``, ``dms``, ``weld``, ``relax``, ``collide``,
            ``total``).
        seam_gap: per-seam maximum 3D gap in metres before welding (empty if none).
        pushed_out: vertices moved out of the mannequin (drapes with ``collide``).
        finish_offset: ``(3, r, r)`` metres, what the finish (smoothing, relax, push-out) moved each pixel of the
            mesh's position map by (:mod:`diffgi.finish_offset`; drapes made with ``keep_for_edits``, else
            ``None``), which the ``carry_finish`` preview of an edit of this drape starts from.
        faults: what keeps a garment made without a pattern from being a whole garment of its class, where that was
            checked (:func:`diffgi.free_pipelines.garment_faults`; empty: nothing), else ``None``.
        garment_class: the class whose panels name the charts of a garment made without a pattern (the label, or
            for an image the class that fits best; :mod:`diffgi.panel_names`), else ``None``.
        report: the drape's :class:`~diffgi.garment.quality.Plausibility` report where whoever made the drape checked
            it (the app's drape process does, off the GUI thread), else ``None``.
    """

    mesh: UVMesh
    gi: GeometryImage
    latent: torch.Tensor
    layout: Layout | None
    timings: dict[str, float] = field(default_factory=dict)
    seam_gap: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pushed_out: int = 0
    finish_offset: np.ndarray | None = None
    report: object | None = None
    garment_class: str | None = None
    faults: tuple[str, ...] | None = None

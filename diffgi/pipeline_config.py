"""What the pipelines read and give back: :class:`PipelineConfig` (``pipeline.json``) and :class:`GarmentResult`."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import torch

from diffgi.charts import Layout
from diffgi.geometry_image import GeometryImage
from diffgi.mesh import UVMesh
from diffgi.models.gi_tensor import BODY_FRAME

CONFIG = "pipeline.json"
TASKS = ("occupancy", "label", "image")


@dataclass(frozen=True)
class PipelineConfig:
    """How a pipeline samples and decodes (stored as ``pipeline.json``)."""

    task: str
    steps: int = 4
    method: str = "euler"
    guidance: float = 1.0
    condition: str = "tsdf"  # occupancy task: one of diffgi.models.conditioning.CONDITIONS
    latent_shift: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    latent_scale: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    labels: tuple[str, ...] = ()
    resolution: int = 256
    base_resolution: int = 1024
    truncation: float = 15.0
    frame_center: tuple[float, float, float] = BODY_FRAME[0]
    frame_scale: float = BODY_FRAME[1]
    vae: str = "vae"  # the VAE folder, relative to the pipeline folder (pipelines may share one)
    ensemble: int = 1  # drape: the latent is the mean of this many samples drawn from one seed (one batch)
    relax: int = 0  # drape: local-global steps of the isometric relax after welding (diffgi.relax; 0: none)
    relax_anchor: float = 1e-3  # drape: the relax's pull toward the decoded positions

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"unknown pipeline task {self.task!r}; choose {', '.join(TASKS)}")
        if self.steps < 1:
            raise ValueError(f"steps must be at least 1, got {self.steps}")
        if self.ensemble < 1:
            raise ValueError(f"ensemble must be at least 1 sample, got {self.ensemble}")
        if self.relax < 0 or not self.relax_anchor > 0:
            raise ValueError(f"relax must be >= 0 steps and relax_anchor > 0, got {self.relax} and {self.relax_anchor}")
        from diffgi.models.conditioning import CONDITIONS

        if self.condition not in CONDITIONS:
            raise ValueError(f"condition {self.condition!r}: choose {', '.join(CONDITIONS)}")

    @classmethod
    def from_json(cls, text: str) -> PipelineConfig:
        d = json.loads(text)
        d.pop("pipeline", None)
        for key in ("latent_shift", "latent_scale", "labels", "frame_center"):
            if key in d:
                d[key] = tuple(d[key])
        return cls(**d)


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
    """

    mesh: UVMesh
    gi: GeometryImage
    latent: torch.Tensor
    layout: Layout | None
    timings: dict[str, float] = field(default_factory=dict)
    seam_gap: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pushed_out: int = 0

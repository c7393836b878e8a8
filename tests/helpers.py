"""Shared test helpers: exact point-to-mesh distances, surface samples, the fixtures folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from diffgi import metrics
from diffgi.garment.io.garmentcode import flat_mesh as garmentcode_mesh  # noqa: F401
from diffgi.mesh import UVMesh
from diffgi.metrics import point_to_surface

REPO = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"


def distance_to_mesh(points_n3: np.ndarray, mesh: UVMesh) -> np.ndarray:
    """Exact distance from each point to the mesh surface."""
    return point_to_surface(points_n3, mesh.verts_v3, mesh.faces_f3)


def sample_surface(mesh: UVMesh, n: int, seed: int = 0) -> np.ndarray:
    """``(n, 3)`` area-uniform random points on the surface."""
    return metrics.sample_surface(mesh.verts_v3, mesh.faces_f3, n, seed)


def read_events(run: Path):
    """The TensorBoard events of a training run (``RUN/tb``, every session's file), loaded in full."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    folder = Path(run) / "tb"
    assert list(folder.glob("events.out.tfevents.*")), f"no TensorBoard events written under {run}"
    acc = EventAccumulator(str(folder), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    return acc


def velocity_fit_losses(model, x0, x1, t, cond: dict, steps: int, lr: float) -> list[float]:
    """The flow-matching MSE of ``model`` over ``steps`` Adam steps on one fixed batch (the path at ``t``)."""
    import torch

    xt = (1 - t[:, None, None, None]) * x0 + t[:, None, None, None] * x1
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        loss = torch.nn.functional.mse_loss(model(xt, t, **cond), x1 - x0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses


def perturbed(model, seed: int = 0, std: float = 0.1):
    """``model`` with every weight moved off its (partly zero) initialisation, so each path carries signal."""
    import torch

    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(std * torch.randn(p.shape, generator=g))
    return model


def tiny_drape_pipeline(steps: int = 2, frame_scale: float | None = None):
    """A small random-weight DrapePipeline (tiny VAE, UNet-Test at 256 px) whose drapes vary with the pattern.

    Its drapes are tangles about 9 m across at the default ``frame_scale`` (1 m); ``frame_scale=0.1`` makes them
    garment-sized, which matters where a test's timing includes software OpenGL filling the 3D view with one."""
    import torch

    from diffgi.models.unet import unet_from_preset
    from diffgi.models.vae import DiffGIVAE
    from diffgi.pipeline import DrapePipeline, PipelineConfig

    torch.manual_seed(0)
    return DrapePipeline(DiffGIVAE("tiny"), perturbed(unet_from_preset("UNet-Test"), std=0.05),
                         PipelineConfig(task="occupancy", steps=steps,
                                        **({} if frame_scale is None else {"frame_scale": frame_scale})))


class PidPipeline:
    """A drape-pipeline stand-in for drape-process tests: answers ``("pid", process id, pattern name)``, takes a
    second over a pattern named ``slow`` and ends its process with exit code 3 on one named ``crash``."""

    def __call__(self, pattern, **kwargs):
        import os
        import time

        if pattern.name == "crash":
            os._exit(3)
        if pattern.name == "slow":
            time.sleep(1.0)
        return ("pid", os.getpid(), pattern.name)


def pid_pipeline() -> PidPipeline:
    """A picklable factory of :class:`PidPipeline`."""
    return PidPipeline()


def studio_window(qtbot, tmp_path, monkeypatch, factory, **kwargs):
    """A DiffGI Studio window for a GUI test: its data folder under ``tmp_path``, no prompts, error dialogs
    recorded in ``window.dialogs`` instead of shown; ``kwargs`` go to :class:`~app.ui.main_window.StudioWindow`."""
    from PySide6.QtWidgets import QMessageBox

    from app.ui.main_window import StudioWindow

    monkeypatch.setenv("DIFFGI_STUDIO_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("DIFFGI_STUDIO_NO_PROMPTS", "1")
    shown: list[str] = []
    monkeypatch.setattr(QMessageBox, "critical", lambda parent, title, text, *a, **k: shown.append(text))
    w = StudioWindow(factory, **kwargs)
    w.dialogs = shown
    qtbot.addWidget(w)
    w.resize(1400, 800)
    w.show()
    qtbot.waitExposed(w)
    return w

"""'Refine with physics': the cloth engine warm-started from the learned drape, off the GUI thread.

Available when the physics extra (Newton + Warp) is installed. A
:class:`RefineJob` runs :func:`diffgi.garment.refine.refine` on its own
QThread, reports progress by signal and stops at the next frame when
cancelled. The first run compiles the engine's kernels (about a minute).
"""

from __future__ import annotations

import importlib.util

from PySide6.QtCore import QObject, QThread, Signal, Slot


def physics_available() -> bool:
    """Whether the physics extra (newton and warp) is installed."""
    return all(importlib.util.find_spec(m) is not None for m in ("newton", "warp"))


class _Worker(QObject):
    """Runs on the job's thread; its signals reach the job (a GUI-thread object) queued."""

    progress = Signal(float)
    finished = Signal(object)
    failed = Signal(str)

    def __init__(self, job: RefineJob) -> None:
        super().__init__()
        self.job = job

    def run(self) -> None:
        job = self.job
        try:
            from diffgi.garment.refine import REFINE_SETTINGS, refine

            result = refine(job.pattern, job.body, job.learned, job.settings or REFINE_SETTINGS, progress=self._tick)
            self.finished.emit(result.to_uvmesh())
        except Exception as exc:  # noqa: BLE001 - any engine failure is reported, the app goes on
            self.failed.emit(str(exc) or type(exc).__name__)
        finally:
            job.thread.quit()

    def _tick(self, fraction: float) -> bool:
        self.progress.emit(float(fraction))
        return not self.job.cancelled


class RefineJob(QObject):
    """One physics refinement; ``start()`` it, ``cancel()`` it; its signals arrive on the GUI thread."""

    progress = Signal(float)  # fraction of the schedule done
    finished = Signal(object)  # the refined garment (UVMesh, one group per panel, pattern-cm UVs)
    failed = Signal(str)

    def __init__(self, pattern, body, learned, settings=None) -> None:
        super().__init__()
        self.pattern, self.body, self.learned, self.settings = pattern, body, learned, settings
        self.cancelled = False
        self.thread = QThread()
        self._worker = _Worker(self)
        self._worker.moveToThread(self.thread)
        self.thread.started.connect(self._worker.run)
        self._worker.progress.connect(self._relay_progress)  # bound slots of this GUI-thread object: queued
        self._worker.finished.connect(self._relay_finished)
        self._worker.failed.connect(self._relay_failed)

    def start(self) -> None:
        self.thread.start()

    def cancel(self) -> None:
        """Stop at the next frame (``failed`` then says it was cancelled)."""
        self.cancelled = True

    def wait(self, ms: int = 10_000) -> bool:
        """Wait for the thread to end."""
        return self.thread.wait(ms)

    @Slot(float)
    def _relay_progress(self, fraction: float) -> None:
        self.progress.emit(fraction)

    @Slot(object)
    def _relay_finished(self, mesh) -> None:
        self.finished.emit(mesh)

    @Slot(str)
    def _relay_failed(self, message: str) -> None:
        self.failed.emit(message)

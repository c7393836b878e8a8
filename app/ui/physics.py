"""'Refine with physics': the cloth engine warm-started from the learned drape, off the GUI thread.

Available when the physics extra (Newton + Warp) is installed. A
:class:`RefineJob` runs :func:`diffgi.garment.refine.refine` on its own
QThread, reports progress by signal and stops at the next frame when
cancelled. The first run compiles the engine's kernels (about a minute).
"""

from __future__ import annotations

import importlib.util

from PySide6.QtCore import QObject, QThread, Signal


def physics_available() -> bool:
    """Whether the physics extra (newton and warp) is installed."""
    return all(importlib.util.find_spec(m) is not None for m in ("newton", "warp"))


class RefineJob(QObject):
    """One physics refinement; ``start()`` it, ``cancel()`` it; results come by signal."""

    progress = Signal(float)  # fraction of the schedule done
    finished = Signal(object)  # the refined garment (UVMesh, one group per panel, pattern-cm UVs)
    failed = Signal(str)

    def __init__(self, pattern, body, learned, settings=None) -> None:
        super().__init__()
        self.pattern, self.body, self.learned, self.settings = pattern, body, learned, settings
        self._cancel = False
        self.thread = QThread()
        self.moveToThread(self.thread)
        self.thread.started.connect(self._run)

    def start(self) -> None:
        self.thread.start()

    def cancel(self) -> None:
        """Stop at the next frame (``failed`` then says it was cancelled)."""
        self._cancel = True

    def wait(self, ms: int = 10_000) -> bool:
        """Wait for the thread to end."""
        return self.thread.wait(ms)

    def _tick(self, fraction: float) -> bool:
        self.progress.emit(float(fraction))
        return not self._cancel

    def _run(self) -> None:
        try:
            from diffgi.garment.refine import REFINE_SETTINGS, refine

            result = refine(self.pattern, self.body, self.learned, self.settings or REFINE_SETTINGS,
                            progress=self._tick)
            self.finished.emit(result.to_uvmesh())
        except Exception as exc:  # noqa: BLE001 - any engine failure is reported, the app goes on
            self.failed.emit(str(exc) or type(exc).__name__)
        finally:
            self.thread.quit()

"""The window's drape actions (a mixin of :class:`~app.ui.main_window.StudioWindow`): when an edit is sent to the
drape worker, what the window does with the preview and the full drape it sends back, and the wait for a full
drape while a preview is shown (:meth:`DrapeActions.full_drape`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtCore import QEventLoop, Qt

if TYPE_CHECKING:
    from diffgi.pipeline_config import GarmentResult

DRAPE_DEBOUNCE_MS = 120
FULL_WAIT_DIALOG_MS = 400  # a wait for the full drape (export while a preview is shown) shows a dialog after this


class DrapeActions:
    """Mixed into the window, which makes ``drapes`` (the :class:`~app.ui.drape_worker.DrapeService`),
    ``_drape_timer`` (the debounce, ``DRAPE_DEBOUNCE_MS``, timing out into :meth:`_trailing_drape`), ``auto_drape``,
    ``_undraped``, ``latency``, ``viewport``, ``display_log``, ``last_result``, ``preview_result`` and
    ``_stop_full_wait``, and declares the signals ``preview_shown``, ``drape_done`` and ``drape_failed``."""

    def _schedule_drape(self) -> None:
        """Drape the changed pattern now if nothing is draping or waiting, else once the edits pause."""
        if not self.auto_drape:
            return
        if self._drape_timer.isActive() or self.drapes.busy:
            self._undraped = True
        else:
            self.request_drape()
        self._drape_timer.start()

    def _trailing_drape(self) -> None:
        if self._undraped:
            self.request_drape()

    def request_drape(self) -> int | None:
        """Send the current pattern to the drape worker (at once); returns the request id, or None if empty."""
        self._undraped = False
        pattern, skipped = self.project.pattern.without_problems()
        if not pattern.panels:
            if self.project.pattern.panels:
                self._on_drape_failed(None, "nothing to drape: " + "; ".join(f"panel '{n}' {q}"
                                                                              for n, q in skipped.items()))
            return None
        return self.drapes.submit(self.project.pattern, seed=self.project.seed, local=True,
                                  body=self.project.body_measurements)

    def _on_preview(self, request, result) -> None:
        self.preview_result = result
        self._show(request, result, "preview, 1 sample", "; the full drape follows")
        self.preview_shown.emit(result)

    def _on_drape(self, request, result) -> None:
        after_preview = self.preview_result is not None
        self.last_result, self.preview_result = result, None
        self._show(request, result, "full quality" if after_preview else "", "")
        self.drape_done.emit(result)

    def _show(self, request, result, quality: str, tail: str) -> None:
        """Put a drape in the 3D view and say in the latency label what it was and what it cost."""
        import time

        t0 = time.perf_counter()
        self.viewport.show_garment(result.mesh, result.mesh.group_names)
        t1 = time.perf_counter()
        self.display_log.append((t0, t1))
        ms = result.timings.get("total", 0.0) * 1e3
        panels = getattr(request, "edit_panels", None)
        mode = f"local re-drape of {', '.join(panels)}" if panels else "drape"
        self.latency.setText(f"{mode}{f' ({quality})' if quality else ''}: {ms:.0f} ms (shown in "
                             f"{(t1 - t0) * 1e3:.0f} ms), {len(result.mesh.verts_v3)} vertices{tail}")

    def _drape_on_its_way(self) -> bool:
        return self.drapes.busy or (self._drape_timer.isActive() and self._undraped)

    def full_drape(self) -> GarmentResult | None:
        """The full-quality drape of the garment shown, for export and refinement: never a preview.

        While a preview is shown, its full drape is waited for (the event loop runs; after
        :data:`FULL_WAIT_DIALOG_MS` a modal dialog offers Cancel), and asked for if none is on its way.

        Returns:
            The :class:`~diffgi.pipeline.GarmentResult` (:attr:`last_result`); ``None`` when there is no
            drape yet, or the wait was cancelled (by the user, by closing the window, or because another
            caller is waiting already).

        Raises:
            RuntimeError: the full drape could not be made (the message says why).
        """
        from PySide6.QtWidgets import QProgressDialog

        if self.preview_result is None:
            return self.last_result
        if self._stop_full_wait is not None:
            self.statusBar().showMessage("Still waiting for the full-quality drape", 5000)
            return None
        if not self._drape_on_its_way() and self.request_drape() is None:
            raise RuntimeError("the full-quality drape could not be made: the pattern has nothing to drape")
        loop, failures, cancelled = QEventLoop(self), [], []
        dialog = QProgressDialog("Waiting for the full-quality drape (a preview is shown)...", "Cancel", 0, 0, self)
        dialog.setWindowTitle("Full drape")
        dialog.setWindowModality(Qt.WindowModality.WindowModal)
        dialog.setMinimumDuration(FULL_WAIT_DIALOG_MS)

        def check(*_) -> None:
            if self.preview_result is None or not self._drape_on_its_way():
                loop.quit()

        def failed(message: str) -> None:
            failures.append(message)
            check()

        def cancel() -> None:
            cancelled.append(True)
            loop.quit()

        self.drape_done.connect(check)
        self.drape_failed.connect(failed)
        dialog.canceled.connect(cancel)
        self._stop_full_wait = cancel
        try:
            loop.exec()
        finally:
            self._stop_full_wait = None
            self.drape_done.disconnect(check)
            self.drape_failed.disconnect(failed)
            dialog.canceled.disconnect(cancel)
            dialog.reset()
            dialog.deleteLater()
        if self.preview_result is None:
            return self.last_result
        if cancelled:
            self.statusBar().showMessage("Stopped waiting for the full-quality drape", 5000)
            return None
        raise RuntimeError("the full-quality drape could not be made: "
                           + (failures[-1] if failures else "the drape worker stopped"))

    def _on_drape_failed(self, request, message: str) -> None:
        self.latency.setText("drape failed")
        self.statusBar().showMessage(message, 8000)
        self.drape_failed.emit(message)

"""The live drape: every edit submits an immutable request; ONE worker drapes the latest one.

:class:`DrapeService` owns a :class:`~PySide6.QtCore.QThread` whose loop waits on
a :class:`threading.Condition` for the single pending request. :meth:`DrapeService.submit`
only swaps that slot and notifies, so it never blocks the GUI: a request that was
still pending is dropped (*superseded*) and counted, a request in progress runs
to its end, except the full drape of a request whose preview is shown: a newer request stops it at its next
stage boundary (:attr:`~DrapeService.cancelled`, counted superseded), so the newer edit's preview does not wait
for a full drape nobody will see. The worker drapes ``pattern.without_problems()[0]`` (panels that cannot
be cut are left out) and keeps its last successful result to serve local edits
(``edit_panels``, :class:`diffgi.pipeline.Edit`); :mod:`app.ui.drape_engine` holds that logic.

Where the drape runs (``isolate``):
    ``True`` (the app's default): in a drape process of its own, started with *spawn* at the
        first request or :meth:`~DrapeService.warm_up`; the worker thread only sends the request
        and waits on the pipe, so the GUI process shares no interpreter lock with the drape's
        NumPy, SciPy and torch calls. A drape process that dies is reported as a failed request
        and the next request starts a new one. The factory must be picklable.
    ``False``: on the worker thread itself (any factory; torch is set to one thread process-wide).

Progressive drapes (``preview``, on by default): when the pipeline averages several samples
(``config.ensemble > 1``) the worker first drapes a request as a quick *preview* (one sample, see
:data:`~app.ui.drape_engine.PREVIEW_ENSEMBLE`) and emits it by :attr:`~DrapeService.previewed`; then,
unless a newer request is pending by then (it supersedes the full drape, which is not made) or arrives
while it runs (it stops it), the full-quality drape of the same request follows by
:attr:`~DrapeService.finished`. A preview is never the
last result that local edits are held to. A pipeline of one sample is draped once, without a preview. A pipeline
whose full drape hands out its own preview part way (:func:`~app.ui.drape_engine.previews_on_the_way`: the shipped
one) is draped once too, and the preview is emitted on the way; a newer request then stops the rest of the drape.

Each full drape is checked for plausibility where it was made, after it is emitted: the designer sees the drape
first and its report (:attr:`~DrapeService.checked`) a moment later. A newer request stops the check between its
parts, so it waits for the check by a few tens of milliseconds at most.

Results reach the GUI thread by queued signals only: the worker emits private
signals that are connected, queued, to the public ones, so :attr:`~DrapeService.started`,
:attr:`~DrapeService.previewed`, :attr:`~DrapeService.finished`, :attr:`~DrapeService.checked`,
:attr:`~DrapeService.failed` and
:attr:`~DrapeService.pipeline_ready` are always emitted on the service's (GUI)
thread and any slot, plain function or lambda connected to them runs there.

Each request ends in exactly one of: *completed* (its full drape was made and ``finished`` emitted),
*failed* (its preview or its full drape failed), *superseded* (a newer request, or shutdown, replaced it
while it was pending or after its preview, so its full drape was not made). Once idle (nothing pending
or running): ``submitted == completed + failed_count + superseded``; :attr:`~DrapeService.previews`
counts the previews emitted besides (each belongs to a request counted once above).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import replace

from PySide6.QtCore import QCoreApplication, QObject, Qt, QThread, Signal

from app.ui.drape_engine import DrapeRequest, default_factory, describe, message, nothing_left
from app.ui.drape_process import ProcessEngine, Superseded, ThreadEngine
from diffgi.garment.pattern import Pattern

__all__ = ["DrapeRequest", "DrapeService", "describe", "nothing_left"]

WORKER_TORCH_THREADS = 1  # torch threads when the drape runs on the worker thread (isolate=False)
_LINGERING: list[QThread] = []  # threads that outlived shutdown's timeout: kept referenced until they end


class _DrapeThread(QThread):
    """The worker thread: runs the service's loop."""

    def __init__(self, loop: Callable[[], None]) -> None:
        super().__init__()
        self._loop = loop
        self.setObjectName("drape-worker")

    def run(self) -> None:
        self._loop()


class DrapeService(QObject):
    """Drapes patterns on one worker, latest request wins.

    Signals (all emitted on the service's thread, i.e. the GUI thread):
        started(request): the worker began a request.
        previewed(request, result): a quick preview of the request's drape (``request.preview`` is
            ``True``); its full drape follows by ``finished`` unless a newer request supersedes it.
        finished(request, result): a :class:`~diffgi.pipeline.GarmentResult`, the full-quality drape.
        checked(request, report): the full drape's :class:`~diffgi.garment.quality.Plausibility` report, made
            where the drape was, after ``finished`` (``None``: a drape that cannot have one); a newer request
            that arrives first stops the check, and its own drape's report follows instead.
        failed(request, message): the drape could not be made; the message says why (``request`` is
            ``None`` when loading the pipeline for :meth:`warm_up`, or checking a drape, failed).
        pipeline_ready(description): the weights are loaded (once).

    Args:
        pipeline_factory: makes the :class:`~diffgi.pipeline.DrapePipeline` (default: the shipped
            weights, ``DrapePipeline.from_pretrained()``). It runs where the drape runs, at the first
            request or :meth:`warm_up`, so constructing the service costs nothing.
        parent: the Qt parent.
        isolate: drape in a process of its own (the factory must be picklable) rather than on the
            worker thread; see the module's docstring.
        preview: show a quick one-sample preview before each full drape of a pipeline that averages
            several samples (see the module's docstring); ``False`` drapes each request once, in full.

    Raises:
        ValueError: ``isolate`` with a factory that cannot be pickled.

    On the worker thread (``isolate=False``) the worker sets ``torch.set_num_threads(1)``
    before its first drape; torch's intra-op pool is process-wide, so the GUI thread keeps
    the other core(s). A drape process uses every core but one.
    """

    started = Signal(object)
    previewed = Signal(object, object)
    finished = Signal(object, object)
    checked = Signal(object, object)
    failed = Signal(object, str)
    pipeline_ready = Signal(str)

    _began = Signal(object)
    _previewed = Signal(object, object)
    _done = Signal(object, object)
    _checked = Signal(object, object)
    _error = Signal(object, str)
    _loaded = Signal(str)

    def __init__(self, pipeline_factory: Callable[[], object] | None = None, parent: QObject | None = None,
                 isolate: bool = False, preview: bool = True) -> None:
        super().__init__(parent)
        factory = pipeline_factory or default_factory
        self._engine = ProcessEngine(factory) if isolate else ThreadEngine(factory)
        self.isolated = bool(isolate)
        self.preview = bool(preview)
        queued = Qt.ConnectionType.QueuedConnection
        self._began.connect(self.started, queued)
        self._previewed.connect(self.previewed, queued)
        self._done.connect(self.finished, queued)
        self._checked.connect(self.checked, queued)
        self._error.connect(self.failed, queued)
        self._loaded.connect(self.pipeline_ready, queued)
        self._cond = threading.Condition()
        # guarded by _cond
        self._pending: DrapeRequest | None = None
        self._running: DrapeRequest | None = None
        self._finishing = False  # the running drape is the full drape of a previewed request (cancellable)
        self._checking = False  # the last full drape's plausibility check is running (cancellable)
        self._warm = False
        self._stopping = False
        self._next_id = 1
        self._submitted = self._completed = self._superseded = self._failed = self._previews = 0
        self._cancelled = 0
        self._thread: _DrapeThread | None = None
        app = QCoreApplication.instance()
        if app is not None:
            app.aboutToQuit.connect(self.shutdown)

    # -- GUI side --------------------------------------------------------------------------------------------
    def submit(self, pattern: Pattern, seed: int = 0, edit_panels: tuple[str, ...] | list[str] | None = None,
               collide: bool = True, local: bool = False, body=None) -> int:
        """Make ``pattern`` the one pending request and return its id; never blocks.

        A pending request that the worker has not started yet is dropped (counted in
        :attr:`superseded`); a request in progress is not interrupted, but a request whose preview is
        in progress or shown gets no full drape, and one whose full drape is running has it stopped at its next
        stage boundary (it is counted in :attr:`superseded` instead; :attr:`cancelled` counts the stopped ones).

        ``body`` (a :class:`~diffgi.garment.templates.Body`) is the mannequin the drape is kept outside of.

        Raises:
            RuntimeError: after :meth:`shutdown`.
        """
        panels = tuple(edit_panels) if edit_panels is not None else None
        with self._cond:
            if self._stopping:
                raise RuntimeError("the drape service is shut down")
            request = DrapeRequest(self._next_id, pattern, int(seed), panels, bool(collide), bool(local),
                                   self.preview, body)
            self._next_id += 1
            self._submitted += 1
            if self._pending is not None:
                self._superseded += 1
            self._pending = request
            if self._finishing or self._checking:  # a previewed request's full drape, or a drape's check: the
                self._engine.stop.set()  # newer request's preview first
            self._cond.notify()
        self._ensure_thread()
        return request.id

    def warm_up(self) -> None:
        """Load the pipeline on the worker thread now (``pipeline_ready`` follows), without a request."""
        with self._cond:
            if self._stopping:
                return
            self._warm = True
            self._cond.notify()
        self._ensure_thread()

    def shutdown(self, timeout_ms: int = 5000) -> bool:
        """Stop the worker (a pending request is dropped, one in progress finishes first); idempotent.

        Returns:
            Whether the thread has ended within ``timeout_ms``.
        """
        with self._cond:
            self._stopping = True
            if self._pending is not None:
                self._superseded += 1
                self._pending = None
            if self._checking:  # a drape's check is not worth waiting for
                self._engine.stop.set()
            self._cond.notify_all()
        thread = self._thread
        if thread is None:
            return True
        if thread.wait(timeout_ms):
            self._thread = None
            return True
        if thread not in _LINGERING:  # never let the QThread object die while it runs
            _LINGERING.append(thread)
            thread.finished.connect(lambda: _LINGERING.remove(thread) if thread in _LINGERING else None)
        return False

    def _ensure_thread(self) -> None:
        if self._thread is None:
            self._thread = _DrapeThread(self._loop)
            self._thread.start()

    # -- counters --------------------------------------------------------------------------------------------
    @property
    def submitted(self) -> int:
        """Requests submitted."""
        with self._cond:
            return self._submitted

    @property
    def completed(self) -> int:
        """Requests draped successfully."""
        with self._cond:
            return self._completed

    @property
    def cancelled(self) -> int:
        """Full drapes stopped part way because a newer request arrived after their preview (each is also counted
        in :attr:`superseded`)."""
        with self._cond:
            return self._cancelled

    @property
    def superseded(self) -> int:
        """Requests dropped before their full drape (a newer one replaced them, or shutdown), pending or previewed."""
        with self._cond:
            return self._superseded

    @property
    def previews(self) -> int:
        """Previews emitted (``previewed``); not requests: each one's request ends in one of the other counters."""
        with self._cond:
            return self._previews

    @property
    def failed_count(self) -> int:
        """Requests that ended in ``failed``."""
        with self._cond:
            return self._failed

    @property
    def worker_pid(self) -> int | None:
        """The drape process's id while it runs (``None`` on the worker thread or before the first drape)."""
        return self._engine.pid

    @property
    def _pipeline(self):
        """The pipeline on the worker thread (``None`` before it loads, and always with ``isolate``)."""
        engine = getattr(self._engine, "engine", None)
        return engine.pipeline if engine is not None else None

    @property
    def busy(self) -> bool:
        """Whether a request is pending or in progress."""
        with self._cond:
            return self._pending is not None or self._running is not None

    # -- worker side -----------------------------------------------------------------------------------------
    def _loop(self) -> None:
        if not self.isolated:
            import torch

            torch.set_num_threads(WORKER_TORCH_THREADS)
        try:
            self._serve()
        finally:
            self._engine.close()

    def _serve(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._warm and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                request, self._pending = self._pending, None
                self._running = request
                self._warm = False
                self._engine.stop.clear()  # a stop meant for what ran before
            if request is None:  # warm_up
                try:
                    self._engine.load(self._loaded.emit)
                except Exception as exc:  # noqa: BLE001 (reported; the next request tries again)
                    self._error.emit(None, message(exc))
                with self._cond:
                    self._running = None
                continue
            self._began.emit(request)
            made = self._drape(request, self._previewing if request.preview else None)
            if made is not None and made[0].preview:
                with self._cond:
                    self._previews += 1
                    go_on = self._pending is None and not self._stopping
                    if not go_on:  # a newer request (or shutdown) supersedes the full drape
                        self._superseded += 1
                        self._running = None
                    else:  # a newer request arriving during the full drape cancels it (cancelled)
                        self._engine.stop.clear()
                        self._finishing = True
                self._previewed.emit(*made)
                made = self._drape(replace(request, preview=False)) if go_on else None
            with self._cond:
                self._finishing = False
            if made is not None:
                with self._cond:
                    self._completed += 1
                    self._running = None
                self._done.emit(*made)
                self._check(*made)

    def _check(self, request: DrapeRequest, result) -> None:
        """Check the full drape just emitted and emit its report by ``checked`` (``result.report`` set too), unless
        a newer request is waiting or arrives meanwhile (its own drape's report follows it instead)."""
        if getattr(result, "report", None) is not None:  # nothing changed: the last drape, checked already
            self._checked.emit(request, result.report)
            return
        with self._cond:
            if self._pending is not None or self._stopping:
                return
            self._engine.stop.clear()
            self._checking = True
        try:
            report = self._engine.check(self._loaded.emit)
        except Superseded:
            return
        except Exception as exc:  # noqa: BLE001 (the drape stands, unchecked; the failure is reported)
            self._error.emit(None, f"cannot check the drape: {message(exc)}")
            return
        finally:
            with self._cond:
                self._checking = False
        if hasattr(result, "report"):
            result.report = report
        self._checked.emit(request, report)

    def _previewing(self, request: DrapeRequest, result) -> None:
        """A full drape's own preview, handed out on its way (:func:`~app.ui.drape_engine.previews_on_the_way`):
        emitted by ``previewed``; the rest of the drape is then stopped by a newer request (at once if one is
        waiting), as a previewed request's full drape is."""
        with self._cond:
            self._previews += 1
            if self._pending is not None or self._stopping:
                self._engine.stop.set()
            else:
                self._finishing = True
        self._previewed.emit(request, result)

    def _drape(self, request: DrapeRequest,
               on_preview: Callable[[DrapeRequest, object], None] | None = None) -> tuple[DrapeRequest, object] | None:
        """``(request as it ran, result)``; ``None`` after a failure (counted and reported: it ends the request).
        A full drape that hands out its own preview gives it to ``on_preview`` on the way."""
        try:
            return self._engine.drape(request, self._loaded.emit, on_preview)
        except Superseded:  # a newer request stopped its full drape: counted as superseded, nothing reported
            with self._cond:
                self._superseded += 1
                self._cancelled += 1
                self._running = None
            return None
        except Exception as exc:  # noqa: BLE001 (any failure is reported; the thread lives on)
            with self._cond:
                self._failed += 1
                self._running = None
            self._error.emit(request, message(exc))
            return None

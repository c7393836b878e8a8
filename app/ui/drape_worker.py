"""The live drape: every edit submits an immutable request; ONE worker thread drapes the latest one.

:class:`DrapeService` owns a :class:`~PySide6.QtCore.QThread` whose loop waits on
a :class:`threading.Condition` for the single pending request. :meth:`DrapeService.submit`
only swaps that slot and notifies, so it never blocks the GUI: a request that was
still pending is dropped (*superseded*) and counted, a request in progress runs
to its end. The worker drapes ``pattern.without_problems()[0]`` (panels that cannot
be cut are left out) and keeps its last successful result to serve local edits
(``edit_panels``, :class:`diffgi.pipeline.Edit`).

Results reach the GUI thread by queued signals only: the worker emits private
signals that are connected, queued, to the public ones, so :attr:`~DrapeService.started`,
:attr:`~DrapeService.finished`, :attr:`~DrapeService.failed` and
:attr:`~DrapeService.pipeline_ready` are always emitted on the service's (GUI)
thread and any slot, plain function or lambda connected to them runs there.

Once idle (nothing pending or running): ``submitted == completed + failed_count + superseded``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, replace

from PySide6.QtCore import QCoreApplication, QObject, Qt, QThread, Signal

from diffgi.garment.pattern import Pattern

WORKER_TORCH_THREADS = 1
_LINGERING: list[QThread] = []  # threads that outlived shutdown's timeout: kept referenced until they end


@dataclass(frozen=True)
class DrapeRequest:
    """One drape to make.

    Attributes:
        id: increasing from 1 in the order of :meth:`DrapeService.submit`.
        pattern: the pattern as drawn (panels with problems are left out of the drape).
        seed: the noise seed.
        edit_panels: re-drape only these panels, holding the rest to the last result (a full
            drape when there is none yet); ``None`` for a full drape.
        collide: push the garment out of the mannequin.
        local: work out ``edit_panels`` on the worker: the panels that differ from the last
            drape's, when the panels, seams and seed are otherwise the same (else a full drape).
    """

    id: int
    pattern: Pattern
    seed: int
    edit_panels: tuple[str, ...] | None = None
    collide: bool = True
    local: bool = False


def _default_factory():
    from diffgi.pipeline import DrapePipeline

    return DrapePipeline.from_pretrained()


def describe(pipeline) -> str:
    """One line about a loaded pipeline (for the status bar)."""
    config = getattr(pipeline, "config", None)
    generator = getattr(pipeline, "generator", None)
    if config is None or generator is None:
        return f"drape model ready ({type(pipeline).__name__})"
    return (f"drape model ready: {type(generator).__name__}, {config.resolution} px, "
            f"{config.steps} {config.method} steps")


def nothing_left(pattern: Pattern, skipped: dict[str, str]) -> str:
    """The message for a pattern none of whose panels can be draped."""
    if not skipped:
        return f"nothing to drape: pattern '{pattern.name}' has no panels"
    return "nothing to drape: " + "; ".join(f"panel '{name}': {why}" for name, why in skipped.items())


class _DrapeThread(QThread):
    """The worker thread: runs the service's loop."""

    def __init__(self, loop: Callable[[], None]) -> None:
        super().__init__()
        self._loop = loop
        self.setObjectName("drape-worker")

    def run(self) -> None:
        self._loop()


class DrapeService(QObject):
    """Drapes patterns on one worker thread, latest request wins.

    Signals (all emitted on the service's thread, i.e. the GUI thread):
        started(request): the worker began a request.
        finished(request, result): a :class:`~diffgi.pipeline.GarmentResult`.
        failed(request, message): the drape could not be made; the message says why (``request`` is
            ``None`` when loading the pipeline for :meth:`warm_up` failed).
        pipeline_ready(description): the weights are loaded (once).

    Args:
        pipeline_factory: makes the :class:`~diffgi.pipeline.DrapePipeline` (default: the shipped
            weights, ``DrapePipeline.from_pretrained()``). It runs on the worker thread, at the first
            request or :meth:`warm_up`, so constructing the service costs nothing.
        parent: the Qt parent.

    The worker sets ``torch.set_num_threads(1)`` before its first drape. torch's intra-op
    pool is process-wide, so this holds for every torch call in the process: the GUI thread
    keeps the other core(s) for rendering and interaction.
    """

    started = Signal(object)
    finished = Signal(object, object)
    failed = Signal(object, str)
    pipeline_ready = Signal(str)

    _began = Signal(object)
    _done = Signal(object, object)
    _error = Signal(object, str)
    _loaded = Signal(str)

    def __init__(self, pipeline_factory: Callable[[], object] | None = None, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._factory = pipeline_factory or _default_factory
        queued = Qt.ConnectionType.QueuedConnection
        self._began.connect(self.started, queued)
        self._done.connect(self.finished, queued)
        self._error.connect(self.failed, queued)
        self._loaded.connect(self.pipeline_ready, queued)
        self._cond = threading.Condition()
        # guarded by _cond
        self._pending: DrapeRequest | None = None
        self._running: DrapeRequest | None = None
        self._warm = False
        self._stopping = False
        self._next_id = 1
        self._submitted = self._completed = self._superseded = self._failed = 0
        # worker thread only
        self._pipeline = None
        self._last_result = None
        self._last_key = None  # (pattern draped, seed, collide) of the last result
        self._thread: _DrapeThread | None = None
        app = QCoreApplication.instance()
        if app is not None:
            app.aboutToQuit.connect(self.shutdown)

    # -- GUI side --------------------------------------------------------------------------------------------
    def submit(self, pattern: Pattern, seed: int = 0, edit_panels: tuple[str, ...] | list[str] | None = None,
               collide: bool = True, local: bool = False) -> int:
        """Make ``pattern`` the one pending request and return its id; never blocks.

        A pending request that the worker has not started yet is dropped (counted in
        :attr:`superseded`); a request in progress is not interrupted.

        Raises:
            RuntimeError: after :meth:`shutdown`.
        """
        panels = tuple(edit_panels) if edit_panels is not None else None
        with self._cond:
            if self._stopping:
                raise RuntimeError("the drape service is shut down")
            request = DrapeRequest(self._next_id, pattern, int(seed), panels, bool(collide), bool(local))
            self._next_id += 1
            self._submitted += 1
            if self._pending is not None:
                self._superseded += 1
            self._pending = request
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
    def superseded(self) -> int:
        """Requests dropped before they started (a newer one replaced them, or shutdown)."""
        with self._cond:
            return self._superseded

    @property
    def failed_count(self) -> int:
        """Requests that ended in ``failed``."""
        with self._cond:
            return self._failed

    @property
    def busy(self) -> bool:
        """Whether a request is pending or in progress."""
        with self._cond:
            return self._pending is not None or self._running is not None

    # -- worker side -----------------------------------------------------------------------------------------
    def _loop(self) -> None:
        import torch

        torch.set_num_threads(WORKER_TORCH_THREADS)
        while True:
            with self._cond:
                while self._pending is None and not self._warm and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                request, self._pending = self._pending, None
                self._running = request
                self._warm = False
            if request is None:  # warm_up
                try:
                    self._load()
                except Exception as exc:  # noqa: BLE001 (reported; the next request tries again)
                    self._error.emit(None, _message(exc))
                with self._cond:
                    self._running = None
                continue
            self._began.emit(request)
            try:
                request, result = self._drape(request)
            except Exception as exc:  # noqa: BLE001 (any failure is reported; the thread lives on)
                with self._cond:
                    self._failed += 1
                    self._running = None
                self._error.emit(request, _message(exc))
            else:
                with self._cond:
                    self._completed += 1
                    self._running = None
                self._done.emit(request, result)

    def _load(self):
        if self._pipeline is None:
            try:
                pipeline = self._factory()
            except Exception as exc:
                raise RuntimeError(f"cannot load the drape model: {_message(exc)}") from exc
            self._pipeline = pipeline
            self._loaded.emit(describe(pipeline))
        return self._pipeline

    def _drape(self, request: DrapeRequest):
        from diffgi.pipeline import Edit

        pipeline = self._load()
        pattern, skipped = request.pattern.without_problems()
        if not pattern.panels:
            raise ValueError(nothing_left(request.pattern, skipped))
        edit = None
        panels = request.edit_panels
        if request.local:
            panels = self._changed_panels(pattern, request.seed)
            if panels == ():  # nothing that the garment depends on changed
                return replace(request, edit_panels=()), self._last_result
        if panels is not None and self._last_result is not None:
            edit = Edit(self._last_result, tuple(panels))
        result = pipeline(pattern, seed=request.seed, edit=edit, collide=request.collide)
        self._last_result, self._last_key = result, (pattern, request.seed, request.collide)
        # the request as it ran: the panels a local request re-draped (None: a full drape)
        return replace(request, edit_panels=None if edit is None else tuple(panels)), result

    def _changed_panels(self, pattern: Pattern, seed: int) -> tuple[str, ...] | None:
        """The panels that differ from the last drape's (``None``: a full drape is needed)."""
        if self._last_result is None or self._last_key is None:
            return None
        last, last_seed, _ = self._last_key
        if last_seed != seed or last.panel_names != pattern.panel_names or last.seams != pattern.seams:
            return None
        if pattern == last:
            return ()
        before = {p.name: p for p in last.panels}
        return tuple(p.name for p in pattern.panels if before[p.name] != p)


def _message(exc: BaseException) -> str:
    if isinstance(exc, ValueError | FileNotFoundError | RuntimeError) and str(exc):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"

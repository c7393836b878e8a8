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
last result that local edits are held to. A pipeline of one sample is draped once, without a preview.

Results reach the GUI thread by queued signals only: the worker emits private
signals that are connected, queued, to the public ones, so :attr:`~DrapeService.started`,
:attr:`~DrapeService.previewed`, :attr:`~DrapeService.finished`, :attr:`~DrapeService.failed` and
:attr:`~DrapeService.pipeline_ready` are always emitted on the service's (GUI)
thread and any slot, plain function or lambda connected to them runs there.

Each request ends in exactly one of: *completed* (its full drape was made and ``finished`` emitted),
*failed* (its preview or its full drape failed), *superseded* (a newer request, or shutdown, replaced it
while it was pending or after its preview, so its full drape was not made). Once idle (nothing pending
or running): ``submitted == completed + failed_count + superseded``; :attr:`~DrapeService.previews`
counts the previews emitted besides (each belongs to a request counted once above).
"""

from __future__ import annotations

import multiprocessing
import pickle
import threading
from collections.abc import Callable
from dataclasses import replace

from PySide6.QtCore import QCoreApplication, QObject, Qt, QThread, Signal

from app.ui.drape_engine import (
    DrapeEngine,
    DrapeRequest,
    StopFlag,
    default_factory,
    describe,
    message,
    nothing_left,
    receive,
    send,
    serve,
    worker_threads,
)
from diffgi.garment.pattern import Pattern

__all__ = ["DrapeRequest", "DrapeService", "describe", "nothing_left"]

POLL_S = 0.25  # how often the worker checks that the drape process is alive while it waits
WORKER_TORCH_THREADS = 1  # torch threads when the drape runs on the worker thread (isolate=False)
_LINGERING: list[QThread] = []  # threads that outlived shutdown's timeout: kept referenced until they end


class Superseded(Exception):
    """The drape in progress was cancelled because a newer request replaced it."""


class _ThreadEngine:
    """Drapes on the calling (worker) thread."""

    pid = None

    def __init__(self, factory: Callable[[], object]) -> None:
        self.engine = DrapeEngine(factory)
        self.stop = threading.Event()  # set: the drape in progress stops at its next stage boundary

    def load(self, on_loaded: Callable[[str], None]) -> None:
        pipeline, made = self.engine.load()
        if made:
            on_loaded(describe(pipeline))

    def drape(self, request: DrapeRequest, on_loaded: Callable[[str], None]):
        from diffgi.pipeline import DrapeCancelled

        self.load(on_loaded)
        try:
            return self.engine.drape(request, self.stop.is_set)
        except DrapeCancelled as exc:
            raise Superseded(str(exc)) from exc

    def close(self) -> None:
        pass


class ProcessEngine:
    """Drapes in a child process (:func:`app.ui.drape_engine.serve`), started on first use and after a crash."""

    def __init__(self, factory: Callable[[], object]) -> None:
        try:
            pickle.dumps(factory)
        except Exception as exc:
            raise ValueError(f"an isolated drape service needs a picklable pipeline factory (a module-level "
                             f"function or functools.partial), not {factory!r}; or pass isolate=False") from exc
        self._factory = factory
        self._proc = None
        self._conn = None
        self._lock = threading.Lock()  # guards _proc and _conn: pid is read from the GUI thread
        # set: the drape in progress stops at its next stage boundary (shared with the drape process)
        self.stop = StopFlag()

    @property
    def pid(self) -> int | None:
        with self._lock:
            return self._proc.pid if self._proc is not None and self._proc.is_alive() else None

    def _ensure(self) -> None:
        with self._lock:
            if self._proc is not None and self._proc.is_alive():
                return
            if self._conn is not None:  # a process that ended while idle
                self._conn.close()
            ctx = multiprocessing.get_context("spawn")
            mine, theirs = ctx.Pipe()
            proc = ctx.Process(target=serve, args=(theirs, self._factory, worker_threads(), self.stop),
                               name="diffgi-drape", daemon=True)
            proc.start()
            theirs.close()
            self._proc, self._conn = proc, mine

    def _exchange(self, msg: tuple, on_loaded: Callable[[str], None]) -> tuple:
        """Send ``msg``; relay ``loaded``; return the answer that ends it."""
        self._ensure()
        conn, proc = self._conn, self._proc
        try:
            send(conn, msg)
            while True:
                while not conn.poll(POLL_S):  # a process that hangs up without closing its pipe still ends this
                    if not proc.is_alive():
                        raise EOFError("the drape process ended")
                reply = receive(conn)
                if reply[0] != "loaded":
                    return reply
                if reply[2]:
                    on_loaded(reply[1])
                if msg[0] == "load":
                    return reply
        except (EOFError, OSError) as exc:
            proc.join(2.0)
            code = proc.exitcode
            with self._lock:
                if self._proc is proc:
                    self._proc = self._conn = None
            conn.close()
            raise RuntimeError(f"the drape process stopped (exit code {code}); the next drape starts a new "
                               f"one") from exc

    def load(self, on_loaded: Callable[[str], None]) -> None:
        reply = self._exchange(("load",), on_loaded)
        if reply[0] == "load_failed":
            raise RuntimeError(reply[1])

    def drape(self, request: DrapeRequest, on_loaded: Callable[[str], None]):
        reply = self._exchange(("drape", request), on_loaded)
        if reply[0] == "failed":
            raise RuntimeError(reply[2])  # already a message
        if reply[0] == "cancelled":
            raise Superseded("the drape was cancelled for a newer request")
        return reply[1], reply[2]

    def close(self) -> None:
        """Ask the process to stop and wait for it (terminated after 2 s)."""
        with self._lock:
            proc, conn, self._proc, self._conn = self._proc, self._conn, None, None
        if proc is None:
            return
        try:
            send(conn, ("stop",))
        except (OSError, ValueError):
            pass
        proc.join(2.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(2.0)
        conn.close()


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
        failed(request, message): the drape could not be made; the message says why (``request`` is
            ``None`` when loading the pipeline for :meth:`warm_up` failed).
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
    failed = Signal(object, str)
    pipeline_ready = Signal(str)

    _began = Signal(object)
    _previewed = Signal(object, object)
    _done = Signal(object, object)
    _error = Signal(object, str)
    _loaded = Signal(str)

    def __init__(self, pipeline_factory: Callable[[], object] | None = None, parent: QObject | None = None,
                 isolate: bool = False, preview: bool = True) -> None:
        super().__init__(parent)
        factory = pipeline_factory or default_factory
        self._engine = ProcessEngine(factory) if isolate else _ThreadEngine(factory)
        self.isolated = bool(isolate)
        self.preview = bool(preview)
        queued = Qt.ConnectionType.QueuedConnection
        self._began.connect(self.started, queued)
        self._previewed.connect(self.previewed, queued)
        self._done.connect(self.finished, queued)
        self._error.connect(self.failed, queued)
        self._loaded.connect(self.pipeline_ready, queued)
        self._cond = threading.Condition()
        # guarded by _cond
        self._pending: DrapeRequest | None = None
        self._running: DrapeRequest | None = None
        self._finishing = False  # the running drape is the full drape of a previewed request (cancellable)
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
            if self._finishing:  # the full drape of a request already previewed: the newer one's preview first
                self._engine.stop.set()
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
            if request is None:  # warm_up
                try:
                    self._engine.load(self._loaded.emit)
                except Exception as exc:  # noqa: BLE001 (reported; the next request tries again)
                    self._error.emit(None, message(exc))
                with self._cond:
                    self._running = None
                continue
            self._began.emit(request)
            made = self._drape(request)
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

    def _drape(self, request: DrapeRequest) -> tuple[DrapeRequest, object] | None:
        """``(request as it ran, result)``; ``None`` after a failure (counted and reported: it ends the request)."""
        try:
            return self._engine.drape(request, self._loaded.emit)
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

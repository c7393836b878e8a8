"""Where the live drape runs: on the service's worker thread (:class:`ThreadEngine`) or in a drape process of
its own (:class:`ProcessEngine`, the app's default; :func:`app.ui.drape_engine.serve` is the other end of its
pipe). Both answer the same calls: :meth:`~ProcessEngine.load`, :meth:`~ProcessEngine.drape` and
:meth:`~ProcessEngine.check` (the last full drape's plausibility report, made where the drape was), and both stop a
full drape or a check at its next stage boundary when :attr:`~ProcessEngine.stop` is set.
"""

from __future__ import annotations

import multiprocessing
import pickle
import threading
from collections.abc import Callable

from app.ui.drape_engine import DrapeEngine, DrapeRequest, StopFlag, describe, receive, send, serve, worker_threads

POLL_S = 0.25  # how often the worker checks that the drape process is alive while it waits


class Superseded(Exception):
    """The drape (or the check) in progress was cancelled because a newer request replaced it."""


class ThreadEngine:
    """Drapes on the calling (worker) thread."""

    pid = None

    def __init__(self, factory: Callable[[], object]) -> None:
        self.engine = DrapeEngine(factory)
        self.stop = threading.Event()  # set: the drape in progress stops at its next stage boundary

    def load(self, on_loaded: Callable[[str], None]) -> None:
        pipeline, made = self.engine.load()
        if made:
            on_loaded(describe(pipeline))

    def drape(self, request: DrapeRequest, on_loaded: Callable[[str], None],
              on_preview: Callable[[DrapeRequest, object], None] | None = None):
        """``(request as it ran, result)`` (:meth:`~app.ui.drape_engine.DrapeEngine.drape`, ``on_preview`` too).

        Raises:
            Superseded: :attr:`stop` was set while it ran.
        """
        from diffgi.pipeline import DrapeCancelled

        self.load(on_loaded)
        try:
            return self.engine.drape(request, self.stop.is_set, on_preview)
        except DrapeCancelled as exc:
            raise Superseded(str(exc)) from exc

    def check(self, on_loaded: Callable[[str], None]):
        """The last full drape's plausibility report (:meth:`~app.ui.drape_engine.DrapeEngine.check`).

        Raises:
            Superseded: :attr:`stop` was set while it ran.
        """
        from diffgi.garment.quality import CheckStopped

        try:
            return self.engine.check(self.stop.is_set)
        except CheckStopped as exc:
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

    def _exchange(self, msg: tuple, on_loaded: Callable[[str], None],
                  on_preview: Callable[[DrapeRequest, object], None] | None = None) -> tuple:
        """Send ``msg``; relay ``loaded`` (and ``previewed`` to ``on_preview``); return the answer that ends it."""
        self._ensure()
        conn, proc = self._conn, self._proc
        try:
            send(conn, msg)
            while True:
                while not conn.poll(POLL_S):  # a process that hangs up without closing its pipe still ends this
                    if not proc.is_alive():
                        raise EOFError("the drape process ended")
                reply = receive(conn)
                if reply[0] == "previewed":  # a full drape's own preview, on its way
                    if on_preview is not None:
                        on_preview(reply[1], reply[2])
                    continue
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

    def drape(self, request: DrapeRequest, on_loaded: Callable[[str], None],
              on_preview: Callable[[DrapeRequest, object], None] | None = None):
        """``(request as it ran, result)``, made in the drape process; a full drape's own preview goes to
        ``on_preview`` on the way.

        Raises:
            Superseded: :attr:`stop` was set while it ran.
            RuntimeError: the drape failed, or the drape process stopped.
        """
        reply = self._exchange(("drape", request), on_loaded, on_preview)
        if reply[0] == "failed":
            raise RuntimeError(reply[2])  # already a message
        if reply[0] == "cancelled":
            raise Superseded("the drape was cancelled for a newer request")
        return reply[1], reply[2]

    def check(self, on_loaded: Callable[[str], None]):
        """The last full drape's plausibility report, made in the drape process.

        Raises:
            Superseded: :attr:`stop` was set while it ran.
            RuntimeError: the check failed, or the drape process stopped.
        """
        reply = self._exchange(("check",), on_loaded)
        if reply[0] == "unchecked":
            raise Superseded("the check was stopped for a newer request")
        if reply[0] == "check_failed":
            raise RuntimeError(reply[1])
        return reply[1]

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

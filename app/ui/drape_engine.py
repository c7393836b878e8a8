"""What the drape worker does with one request, wherever it runs: on a thread, or in its own process.

:class:`DrapeEngine` holds the pipeline and the last result (for local edits) and turns a
:class:`DrapeRequest` into ``(request as it ran, GarmentResult)``. A request marked ``preview`` is
draped quickly (:func:`preview_settings`: one sample, no relax, a coarser mesh) and is never kept
as the last result: local edits, the preview's and the full drape's after it alike, are held to the
last *full* drape. :func:`serve` is the loop of the
drape process (:mod:`app.ui.drape_worker` starts it with ``multiprocessing``'s *spawn*): the GUI
process then shares no interpreter lock with the drape, so NumPy, SciPy and torch work there never
holds up the event loop. This module imports no Qt, so the drape process does not load it.

Messages on the pipe, GUI side to process: ``("load",)``, ``("drape", request)``, ``("stop",)``;
process to GUI side: ``("loaded", description, made now)``, ``("load_failed", message)``,
``("previewed", request, preview)`` (a full drape's own preview, part way: :func:`previews_on_the_way`),
``("done", request, result)``, ``("failed", request, message)``.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass, replace

from diffgi.garment.pattern import Pattern
from diffgi.garment.templates import Body

DRAPE_NICE = 10  # the drape process's niceness above the GUI's where the idle class is not available (POSIX)
PREVIEW_ENSEMBLE = 1  # samples in a preview drape (the full drape averages the pipeline's config.ensemble)
# Relax steps in a preview: none. On the shipped weights the 10 steps are about 40 % of a one-sample drape (1104 vs
# 660 ms on a loaded 2-core machine, docs/results.md); without them a preview costs what the <= 250 ms target allows.
PREVIEW_RELAX = 0
# A preview's mesh is extracted at the geometry image's resolution over this (``mesh_resolution``): a quarter of the
# vertices, so its smoothing, push-out, transfer and first frame cost a quarter (tee: 46k -> 12k vertices, the
# finish 190 -> 50 ms; docs/results.md). The full drape after it has every vertex.
PREVIEW_COARSEN = 2
# Sampler steps of a preview, where the pipeline takes more: on the test split a one-sample preview with its mesh at
# half resolution lands 6.757 cm from the physics drape with 2 steps against 6.713 cm with the shipped 4
# (docs/results.md), for half the sampling time.
PREVIEW_STEPS = 2
# A pipeline with a student (training/train_student.py) previews by it instead: the full drape's ensemble mean in
# one network evaluation, in place of PREVIEW_STEPS of one sample (docs/results.md, issue 28, fifth session).


def _takes(pipeline, name: str) -> bool:
    """Whether calling ``pipeline`` takes the keyword ``name`` by name (a stand-in taking ``**kwargs`` does not)."""
    import inspect

    try:
        return name in inspect.signature(pipeline).parameters
    except (TypeError, ValueError):
        return False


def preview_settings(pipeline) -> dict:
    """The keyword arguments that make ``pipeline``'s drape a preview: :data:`PREVIEW_ENSEMBLE` sample,
    :data:`PREVIEW_RELAX` relax steps, at most :data:`PREVIEW_STEPS` sampler steps and, where the pipeline says its
    resolution, the mesh at that over :data:`PREVIEW_COARSEN`. A pipeline with a preview decoder decodes by it
    (``preview_decode``: a sixth of the full decoder's time, straight to the coarse mesh's positions); otherwise,
    where it can, a local edit's preview decodes only the latent cells it re-sampled (``region_decode``: a tee
    sleeve's in about a third of the whole decode's time, docs/results.md). Where it can, an edit's preview starts
    from what the last full drape's finish did (``carry_finish``), so its held panels stay where that drape put
    them. A pipeline with a student samples by it (``student``: one network evaluation for the latent)."""
    quick: dict = {"ensemble": PREVIEW_ENSEMBLE, "relax": PREVIEW_RELAX}
    config = getattr(pipeline, "config", None)
    if getattr(pipeline, "student", None) is not None and _takes(pipeline, "student"):
        quick["student"] = True
    elif isinstance(getattr(config, "steps", None), int) and config.steps > PREVIEW_STEPS:
        quick["steps"] = PREVIEW_STEPS
    resolution = getattr(config, "resolution", None)
    if getattr(pipeline, "preview", None) is not None and _takes(pipeline, "preview_decode"):
        quick["preview_decode"] = True  # meshed at the preview decoder's own resolution
    elif isinstance(resolution, int) and resolution // PREVIEW_COARSEN >= 32:
        quick["mesh_resolution"] = resolution // PREVIEW_COARSEN
    if _takes(pipeline, "region_decode") and "preview_decode" not in quick:
        quick["region_decode"] = True
    if _takes(pipeline, "carry_finish"):  # the held panels where the last full drape's finish put them
        quick["carry_finish"] = True
    return quick


def previews_on_the_way(pipeline) -> bool:
    """Whether ``pipeline``'s full drape can hand out its own preview part way (``on_preview``) instead of a preview
    drape made before it: its latent is the student's, as a preview's is (so the preview is the same), and it has a
    preview decoder (which the preview is decoded by)."""
    quick = preview_settings(pipeline)
    return (_takes(pipeline, "on_preview") and quick.get("student", False) and quick.get("preview_decode", False)
            and bool(getattr(getattr(pipeline, "config", None), "use_student", False)))


def full_settings(pipeline) -> dict:
    """The keyword arguments of a full drape: where the pipeline can, it keeps what the previews of its edits need
    (``keep_for_edits``)."""
    return {"keep_for_edits": True} if _takes(pipeline, "keep_for_edits") else {}


def process_threads() -> list[int]:
    """The native ids of this process's threads (Linux); ``[0]``, the calling thread, elsewhere."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def lower_priority() -> str:
    """Put every thread of the calling process below every ordinary one in the CPU scheduler; what it did, in words.

    Linux: the ``SCHED_IDLE`` class, so the GUI process and the X server preempt the drape the
    moment they wake up and it only runs on a CPU they leave. Elsewhere on POSIX: niceness
    :data:`DRAPE_NICE`. ``DIFFGI_DRAPE_SCHED=nice`` chooses the niceness on Linux too. Both are
    per thread on Linux: the threads that imports started before this call (torch's among them)
    are moved too, and threads started later inherit the setting.
    """
    threads = process_threads()
    idle = getattr(os, "SCHED_IDLE", None)
    if idle is not None and os.environ.get("DIFFGI_DRAPE_SCHED", "idle") != "nice":
        try:
            for tid in threads:
                os.sched_setscheduler(tid, idle, os.sched_param(0))
            return "SCHED_IDLE"
        except OSError:
            pass
    if hasattr(os, "setpriority"):
        for tid in threads:
            with contextlib.suppress(OSError):  # a thread that has ended since the listing
                os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + DRAPE_NICE))
        return f"nice {DRAPE_NICE}"
    return "unchanged"


class StopFlag:
    """A stop shared with the drape process through one byte of shared memory, with no lock.

    A :class:`multiprocessing.Event` takes a semaphore on every set, clear and look, and the drape
    process, which runs below everything else (:func:`lower_priority`), can be preempted holding it:
    the GUI side would then wait until that process next gets a CPU. A byte needs no lock: a stop
    seen one stage late only stops the drape at the next stage boundary. Hand it to the drape
    process as an argument of its :class:`multiprocessing.Process` (shared memory crosses at spawn).
    """

    def __init__(self) -> None:
        self._flag = multiprocessing.get_context("spawn").RawValue(ctypes.c_bool, False)

    def set(self) -> None:
        """Ask the drape in progress to stop at its next stage boundary."""
        self._flag.value = True

    def clear(self) -> None:
        """Take the stop back (before the drape it is not meant for starts)."""
        self._flag.value = False

    def is_set(self) -> bool:
        """Whether a stop is asked for (the drape process's ``cancel``)."""
        return bool(self._flag.value)


def send(conn, msg: tuple) -> None:
    """Send a message down a drape pipe, by value.

    A plain pickle, not the pipe's own ``send``: that one hands torch tensors over as shared memory
    (torch registers that with multiprocessing), so taking a result in would block the GUI process's
    worker thread on a socket to a resource-sharing thread of the (lowest-priority) drape process.
    """
    conn.send_bytes(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))


def receive(conn) -> tuple:
    """The next message :func:`send` put down a drape pipe (blocks; ``EOFError`` when the other end closed)."""
    return pickle.loads(conn.recv_bytes())


@dataclass(frozen=True)
class DrapeRequest:
    """One drape to make.

    Attributes:
        id: increasing from 1 in the order of :meth:`~app.ui.drape_worker.DrapeService.submit`.
        pattern: the pattern as drawn (panels with problems are left out of the drape).
        seed: the noise seed.
        edit_panels: re-drape only these panels, holding the rest to the last result (a full
            drape when there is none yet); ``None`` for a full drape.
        collide: push the garment out of the mannequin.
        local: work out ``edit_panels`` on the worker: the panels that differ from the last
            drape's, when the panels, seams and seed are otherwise the same (else a full drape).
        preview: make a quick preview of the drape (:data:`PREVIEW_ENSEMBLE` sample,
            :data:`PREVIEW_RELAX` relax steps) rather than the full-quality one. In the request as it ran
            (:meth:`DrapeEngine.drape`) it is ``True`` only when a preview was made: a pipeline that
            averages no more samples than a preview (or a request that changed nothing) gives its full
            drape at once.
        body: the measurements of the mannequin the garment is kept outside of (``None``: the
            pipeline's own body); a new body makes a full drape.
    """

    id: int
    pattern: Pattern
    seed: int
    edit_panels: tuple[str, ...] | None = None
    collide: bool = True
    local: bool = False
    preview: bool = False
    body: Body | None = None


def default_factory():
    """The shipped weights: ``DrapePipeline.from_pretrained()``."""
    from diffgi.pipeline import DrapePipeline

    return DrapePipeline.from_pretrained()


def describe(pipeline) -> str:
    """One line about a loaded pipeline (for the status bar)."""
    config = getattr(pipeline, "config", None)
    generator = getattr(pipeline, "generator", None)
    if config is None or generator is None:
        return f"drape model ready ({type(pipeline).__name__})"
    mean = f", mean of {config.ensemble} samples" if getattr(config, "ensemble", 1) > 1 else ""
    relax = f", {config.relax} relax steps" if getattr(config, "relax", 0) > 0 else ""
    how = f"{config.steps} {config.method} steps{mean}"
    if getattr(config, "use_student", False) and getattr(pipeline, "student", None) is not None:
        how = "the student's one evaluation"
    return f"drape model ready: {type(generator).__name__}, {config.resolution} px, {how}{relax}"


def previews(pipeline) -> bool:
    """Whether a preview of ``pipeline``'s drapes is quicker than the drape: it averages more samples than one.

    A pipeline (or stand-in) without a ``config`` is draped at once, without a preview.
    """
    return getattr(getattr(pipeline, "config", None), "ensemble", 1) > PREVIEW_ENSEMBLE


def nothing_left(pattern: Pattern, skipped: dict[str, str]) -> str:
    """The message for a pattern none of whose panels can be draped."""
    if not skipped:
        return f"nothing to drape: pattern '{pattern.name}' has no panels"
    return "nothing to drape: " + "; ".join(f"panel '{name}': {why}" for name, why in skipped.items())


def message(exc: BaseException) -> str:
    """A one-line description of a failure for the status bar."""
    if isinstance(exc, ValueError | FileNotFoundError | RuntimeError) and str(exc):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


class DrapeEngine:
    """The pipeline, made on first use by ``factory``, and the last result it made.

    Args:
        factory: makes the :class:`~diffgi.pipeline.DrapePipeline` (called once, by :meth:`load`).
    """

    def __init__(self, factory: Callable[[], object]) -> None:
        self._factory = factory
        self.pipeline = None
        self._last_result = None
        self._last_key = None  # (pattern draped, seed, collide) of the last result
        self._body = None  # the measurements of the pipeline's mannequin, when a request set it

    def load(self) -> tuple[object, bool]:
        """The pipeline and whether this call made it.

        Raises:
            RuntimeError: the factory failed (the next call tries again).
        """
        if self.pipeline is not None:
            return self.pipeline, False
        try:
            pipeline = self._factory()
        except Exception as exc:
            raise RuntimeError(f"cannot load the drape model: {message(exc)}") from exc
        self.pipeline = pipeline
        return pipeline, True

    @property
    def last_result(self):
        """The last full drape (the one local edits are held to); ``None`` before the first. Never a preview."""
        return self._last_result

    def drape(self, request: DrapeRequest, cancel: Callable[[], bool] | None = None,
              on_preview: Callable[[DrapeRequest, object], None] | None = None) -> tuple[DrapeRequest, object]:
        """Make ``request``'s garment; returns the request as it ran and the :class:`~diffgi.pipeline.GarmentResult`.

        In the returned request ``edit_panels`` is the panels that were re-draped (``None``: a full
        drape; ``()``: nothing the garment depends on changed, the last result is returned) and
        ``preview`` whether the garment is a preview (see :class:`DrapeRequest`). A preview is held to
        the last full drape like any local edit and does not replace it, so the full drape that follows
        re-drapes the same panels. ``cancel`` goes to a pipeline that takes it (checked at its stage boundaries).

        Given ``on_preview``, a preview request of a pipeline whose full drape hands out its own preview
        (:func:`previews_on_the_way`) is draped in full at once: ``on_preview(request as previewed, preview)`` is
        called part way, and the full drape is returned (one drape instead of a preview drape and a full one: the
        full drape is shown about a preview's time sooner). Otherwise a preview request makes the preview only.

        Raises:
            DrapeCancelled: ``cancel`` said so (nothing is kept).
            ValueError: no panel of the pattern can be draped.
            RuntimeError: the pipeline cannot be loaded.
        """
        from diffgi.pipeline import Edit

        pipeline, _ = self.load()
        if request.body is not None and request.body != self._body:
            from diffgi.garment.body import mannequin

            pipeline.body = mannequin(request.body)
            self._body, self._last_result, self._last_key = request.body, None, None  # a new body: a full drape
        pattern, skipped = request.pattern.without_problems()
        if not pattern.panels:
            raise ValueError(nothing_left(request.pattern, skipped))
        edit = None
        panels = request.edit_panels
        if request.local:
            panels = self._changed_panels(pattern, request.seed)
            if panels == ():
                return replace(request, edit_panels=(), preview=False), self._last_result
        if panels is not None and self._last_result is not None:
            edit = Edit(self._last_result, tuple(panels))
        preview = request.preview and previews(pipeline)
        ran = replace(request, edit_panels=None if edit is None else tuple(panels), preview=preview)
        on_the_way = preview and on_preview is not None and previews_on_the_way(pipeline)
        preview = preview and not on_the_way
        quick = preview_settings(pipeline) if preview else full_settings(pipeline)
        if on_the_way:
            quick["on_preview"] = lambda made: on_preview(ran, made)
        if cancel is not None and not preview and _takes(pipeline, "cancel"):  # a preview is over too soon to stop
            quick["cancel"] = cancel
        result = pipeline(pattern, seed=request.seed, edit=edit, collide=request.collide, **quick)
        if not preview:
            self._last_result, self._last_key = result, (pattern, request.seed, request.collide)
        return replace(ran, preview=preview), result

    def check(self, cancel: Callable[[], bool] | None = None):
        """The plausibility report of the last full drape, made here where the drape was made (so that the GUI
        thread only shows it), set on it (``result.report``) and returned. A drape is sent to the GUI before it
        is checked: the report (150 ms for a 46k-vertex drape) follows it. ``None`` for a drape that cannot have
        one (no drape yet, a stand-in pipeline or result, a drape without pattern UVs).

        Raises:
            CheckStopped: ``cancel`` said so, between the check's parts.
        """
        result, pipeline = self._last_result, self.pipeline
        if result is None or not hasattr(result, "report") or not hasattr(pipeline, "collider"):
            return None
        if result.report is None:
            from diffgi.garment.quality import plausibility

            try:
                result.report = plausibility(result.mesh, collider=pipeline.collider, cancel=cancel)
            except ValueError:  # no pattern UVs: nothing to measure it against
                return None
        return result.report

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


def serve(conn, factory: Callable[[], object], torch_threads: int, cancel=None) -> None:
    """The drape process: answer the GUI side's messages on ``conn`` until ``("stop",)`` or a closed pipe.

    Args:
        conn: this end of a :func:`multiprocessing.Pipe`.
        factory: a picklable pipeline factory (a module-level function or a :func:`functools.partial`).
        torch_threads: torch's intra-op threads in this process.
        cancel: a :class:`StopFlag` the GUI side sets to stop the drape in progress at its next stage
            boundary (answered ``("cancelled", request)``), or a plausibility check between its parts (answered
            ``("unchecked",)``); ``None``: both run to their end.

    Messages: ``("load",)``, ``("drape", request)`` (answered ``("done", request, result)``), ``("check",)``
    (the last full drape's report: ``("checked", report)``) and ``("stop",)``.
    """
    import faulthandler
    import signal

    import torch

    from diffgi.garment.quality import CheckStopped
    from diffgi.pipeline import DrapeCancelled

    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 PID` prints where the drape process is (for a drape that hangs)
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    lower_priority()  # the GUI process wins the CPU when they compete for it
    torch.set_num_threads(max(1, int(torch_threads)))
    engine = DrapeEngine(factory)
    while True:
        try:
            msg = receive(conn)
        except (EOFError, OSError):  # the GUI process went away
            return
        kind = msg[0]
        if kind == "stop":
            return
        if kind == "check":  # the last full drape's report (answered "unchecked" when a stop stopped it)
            try:
                send(conn, ("checked", engine.check(None if cancel is None else cancel.is_set)))
            except CheckStopped:
                send(conn, ("unchecked",))
            except Exception as exc:  # noqa: BLE001 (reported; the drape stands, unchecked)
                send(conn, ("check_failed", message(exc)))
            continue
        if kind == "load" or kind == "drape":
            try:
                pipeline, made = engine.load()
            except Exception as exc:  # noqa: BLE001 (reported; the next message tries again)
                send(conn, ("load_failed", message(exc)) if kind == "load" else ("failed", msg[1], message(exc)))
                continue
            if made and hasattr(pipeline, "network_threads"):
                pipeline.network_threads = network_threads()
            if made or kind == "load":  # a load is always answered; a drape says so only when it loaded
                send(conn, ("loaded", describe(pipeline), made))
        if kind == "drape":
            try:
                request, result = engine.drape(msg[1], None if cancel is None else cancel.is_set,
                                               lambda ran, made: send(conn, ("previewed", ran, made)))
            except DrapeCancelled:
                send(conn, ("cancelled", msg[1]))
            except Exception as exc:  # noqa: BLE001 (any failure is reported; the process lives on)
                send(conn, ("failed", msg[1], message(exc)))
            else:
                send(conn, ("done", request, result))


def worker_threads() -> int:
    """torch threads of a drape process for everything but the networks: one (``bench_threads``: the relax and
    the push-out gain nothing from a second thread on a quiet machine and take 2.3x as long with one beside a
    busy core, where small ops stall one another)."""
    return 1


def network_threads() -> int:
    """Threads of a drape process's networks (sampling and decoding): ``$DIFFGI_DRAPE_THREADS``, else every core
    but one, which the GUI keeps.

    On two cores ``DIFFGI_DRAPE_THREADS=2`` drapes sooner (``bench_app``: edit -> first drape shown 1614 ms against
    2161 ms in one session's runs); the default keeps a core for the GUI until the event-loop stall test has passed
    in CI with it.

    Raises:
        ValueError: ``$DIFFGI_DRAPE_THREADS`` is not a whole number from 1 to 256.
    """
    given = os.environ.get("DIFFGI_DRAPE_THREADS", "").strip()
    if given:
        if not given.isdigit() or not 1 <= int(given) <= 256:
            raise ValueError(f"DIFFGI_DRAPE_THREADS={given!r}: give a whole number of threads from 1 to 256")
        return int(given)
    return max(1, (os.cpu_count() or 2) - 1)

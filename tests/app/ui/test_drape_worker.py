"""The live-drape service: one worker thread, latest request wins, results by queued signal."""

from __future__ import annotations

import functools
import os
import textwrap
import threading
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("PySide6")

import torch  # noqa: E402
from helpers import pid_pipeline, tiny_drape_pipeline  # noqa: E402
from PySide6.QtCore import QThread  # noqa: E402

from app.ui.drape_process import Superseded  # noqa: E402
from app.ui.drape_worker import DrapeRequest, DrapeService  # noqa: E402
from diffgi.garment import templates  # noqa: E402
from diffgi.garment.pattern import Edge, Panel, Pattern  # noqa: E402

TIMEOUT = 20_000  # ms; a tiny drape takes a fraction of a second


@pytest.fixture(scope="module")
def tiny_pipe():
    """The tiny random drape pipeline (UNet-Test needs 256 px)."""
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def skirt_pattern():
    return templates.make("skirt")


class Recorder:
    """A pipeline stand-in that forwards to ``inner`` (or returns a token) and records each call."""

    def __init__(self, inner=None, gate: threading.Event | None = None, error: Exception | None = None) -> None:
        self.inner, self.gate, self.error = inner, gate, error
        self.calls: list[dict] = []
        self.entered = threading.Event()

    def __call__(self, pattern, **kwargs):
        self.calls.append({"pattern": pattern, "threads": torch.get_num_threads(),
                           "gui": QThread.currentThread() is _gui_thread(), **kwargs})
        self.entered.set()
        if self.gate is not None:
            self.gate.wait(30)
        if self.error is not None:
            raise self.error
        return self.inner(pattern, **kwargs) if self.inner is not None else ("result", pattern.name)

    def __getattr__(self, name: str):  # config, generator... of the wrapped pipeline
        inner = self.__dict__.get("inner")
        if inner is None:
            raise AttributeError(name)
        return getattr(inner, name)


def _gui_thread():
    from PySide6.QtWidgets import QApplication

    return QApplication.instance().thread()


@pytest.fixture
def make_service(qapp):
    threads = torch.get_num_threads()
    made = []

    def make(factory, isolate: bool = False) -> DrapeService:
        s = DrapeService(factory, isolate=isolate)
        made.append(s)
        return s

    yield make
    for s in made:
        assert s.shutdown()
    torch.set_num_threads(threads)  # the worker set the process-wide pool to one thread


def _collect(service: DrapeService) -> dict[str, list]:
    got = {"started": [], "finished": [], "failed": [], "ready": [], "threads": []}
    service.started.connect(lambda r: got["started"].append(r.id))
    service.finished.connect(lambda r, res: (got["finished"].append((r, res)),
                                             got["threads"].append(QThread.currentThread() is _gui_thread())))
    service.failed.connect(lambda r, msg: got["failed"].append((r.id if r is not None else None, msg)))
    service.pipeline_ready.connect(got["ready"].append)
    return got


def test_a_drape_arrives_on_the_gui_thread(qtbot, make_service, tiny_pipe, skirt_pattern):
    made_on = []

    def factory():
        made_on.append(QThread.currentThread() is _gui_thread())
        return Recorder(tiny_pipe)

    service = make_service(factory)
    got = _collect(service)
    assert made_on == [] and not service.busy  # nothing loads before the first request
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT) as blocker:
        rid = service.submit(skirt_pattern, seed=3, collide=False)
    request, result = blocker.args
    assert isinstance(request, DrapeRequest) and request.id == rid == 1 and request.seed == 3
    assert result.mesh.group_names == skirt_pattern.panel_names and len(result.mesh.faces_f3) > 0
    assert made_on == [False] and got["threads"] == [True]  # loaded on the worker, delivered on the GUI thread
    assert got["started"] == [1] and len(got["ready"]) == 1 and "UNetTiny, 256 px" in got["ready"][0]
    pipe = service._pipeline
    assert pipe.calls[0]["threads"] == 1 and not pipe.calls[0]["gui"]  # torch.set_num_threads(1) on the worker
    assert (service.submitted, service.completed, service.superseded, service.failed_count) == (1, 1, 0, 0)
    assert not service.busy
    # the welded drape in the viewport: its two seams are drawn
    from app.ui.viewport import GarmentViewport

    view = GarmentViewport()
    qtbot.addWidget(view)
    view.set_seam_overlay(True)
    view.show_garment(result.mesh, skirt_pattern.panel_names)
    assert view.garment_faces == len(result.mesh.faces_f3) and view.seam_segments > 10
    view.close_plotter()


def test_latest_request_wins(qtbot, make_service, tiny_pipe, skirt_pattern):
    service = make_service(lambda: tiny_pipe)
    got = _collect(service)
    service.warm_up()
    qtbot.waitUntil(lambda: len(got["ready"]) == 1, timeout=TIMEOUT)
    ids = [service.submit(skirt_pattern, seed=k, collide=False) for k in range(50)]
    qtbot.waitUntil(lambda: bool(got["finished"]) and got["finished"][-1][0].id == ids[-1], timeout=TIMEOUT)
    qtbot.waitUntil(lambda: not service.busy, timeout=TIMEOUT)
    done = [r.id for r, _ in got["finished"]]
    assert ids == list(range(1, 51)) and done == sorted(done) and done[-1] == 50
    assert service.submitted == 50 and service.completed == len(done) < 10
    assert service.superseded + service.completed == service.submitted and service.failed_count == 0
    assert got["started"] == done and len(got["ready"]) == 1
    last_request, last_result = got["finished"][-1]
    assert last_request.seed == 49 and len(last_result.mesh.faces_f3) > 0


def test_submit_never_waits_for_a_drape_in_progress(qtbot, make_service, skirt_pattern):
    gate = threading.Event()
    slow = Recorder(gate=gate)
    service = make_service(lambda: slow)
    got = _collect(service)
    with qtbot.waitSignal(service.started, timeout=TIMEOUT):
        service.submit(skirt_pattern)
    assert slow.entered.wait(5)
    second = service.submit(skirt_pattern, seed=1)  # returns while the first drape is blocked
    third = service.submit(skirt_pattern, seed=2)
    assert (second, third) == (2, 3) and not gate.is_set() and service.busy and len(slow.calls) == 1
    assert service.superseded == 1 and service.completed == 0  # 2 was dropped for 3; 1 was not interrupted
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT, check_params_cb=lambda r, _: r.id == 3):
        gate.set()
    assert [r.id for r, _ in got["finished"]] == [1, 3] and [c["seed"] for c in slow.calls] == [0, 2]
    assert got["finished"][0][1] == ("result", skirt_pattern.name)


def test_a_pattern_with_nothing_to_drape_fails_and_the_worker_lives_on(qtbot, make_service, skirt_pattern):
    bow_tie = Panel("front", ((0, 0), (20, 20), (20, 0), (0, 20)), (Edge(),) * 4)
    service = make_service(lambda: Recorder())
    with qtbot.waitSignal(service.failed, timeout=TIMEOUT) as blocker:
        service.submit(Pattern("bad", (bow_tie,)))
    request, message = blocker.args
    assert request.id == 1 and message.startswith("nothing to drape: panel 'front': the outline is not simple")
    with qtbot.waitSignal(service.failed, timeout=TIMEOUT) as blocker:
        service.submit(Pattern("empty", ()))
    assert blocker.args[1] == "nothing to drape: pattern 'empty' has no panels"
    # a bad panel beside good ones is left out of the drape
    mixed = Pattern("mixed", (*skirt_pattern.panels, Panel("yoke", bow_tie.vertices, bow_tie.edges)),
                    skirt_pattern.seams)
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT) as blocker:
        service.submit(mixed)
    assert service._pipeline.calls[-1]["pattern"].panel_names == skirt_pattern.panel_names
    assert (service.submitted, service.completed, service.failed_count) == (3, 1, 2)


def test_pipeline_errors_become_failed(qtbot, make_service, skirt_pattern):
    broken = Recorder(error=ValueError("the drape has no surface"))
    service = make_service(lambda: broken)
    with qtbot.waitSignal(service.failed, timeout=TIMEOUT) as blocker:
        service.submit(skirt_pattern)
    assert blocker.args[1] == "the drape has no surface"
    broken.error = ZeroDivisionError("division by zero")
    with qtbot.waitSignal(service.failed, timeout=TIMEOUT) as blocker:
        service.submit(skirt_pattern)
    assert blocker.args[1] == "ZeroDivisionError: division by zero"
    broken.error = None
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        service.submit(skirt_pattern)
    assert service.failed_count == 2 and service.completed == 1


def test_a_factory_that_fails_is_reported_and_retried(qtbot, make_service, skirt_pattern):
    tries = []

    def factory():
        tries.append(1)
        if len(tries) == 1:
            raise FileNotFoundError("resources/weights/drape: no pipeline.json; not a pipeline folder")
        return Recorder()

    service = make_service(factory)
    with qtbot.waitSignal(service.failed, timeout=TIMEOUT) as blocker:
        service.warm_up()
    assert blocker.args == [None, "cannot load the drape model: resources/weights/drape: no pipeline.json; "
                                  "not a pipeline folder"]
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        service.submit(skirt_pattern)
    assert len(tries) == 2 and service.failed_count == 0 and service.completed == 1


def test_edit_panels_redrape_only_those(qtbot, make_service, tiny_pipe, skirt_pattern):
    service = make_service(lambda: Recorder(tiny_pipe))
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT) as first:
        service.submit(skirt_pattern, seed=5, edit_panels=["front"], collide=False)  # no result yet: full
    calls = service._pipeline.calls
    assert calls[0]["edit"] is None
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT) as second:
        service.submit(skirt_pattern, seed=5, edit_panels=["front"], collide=False)
    previous, edited = first.args[1], second.args[1]
    edit = calls[1]["edit"]
    assert edit is not None and edit.previous is previous and edit.panels == ("front",)
    assert second.args[0].edit_panels == ("front",)
    mask = tiny_pipe.edit_mask([edited.gi.chart, previous.gi.chart], [0])
    keep = mask[0, 0] == 0
    assert keep.any() and (~keep).any()
    assert torch.equal(edited.latent[0][:, keep], previous.latent[0][:, keep])  # held outside the front panel
    assert not torch.equal(edited.latent, previous.latent)


def test_shutdown_is_clean_and_idempotent(qtbot, make_service, skirt_pattern):
    gate = threading.Event()
    slow = Recorder(gate=gate)
    service = make_service(lambda: slow)
    assert service.shutdown() and service.shutdown()  # never started
    service = make_service(lambda: slow)
    with qtbot.waitSignal(service.started, timeout=TIMEOUT):
        service.submit(skirt_pattern)
    service.submit(skirt_pattern, seed=1)  # pending: dropped by shutdown
    assert not service.shutdown(timeout_ms=50)  # the drape in progress is not interrupted
    gate.set()
    assert service.shutdown() and service.shutdown()
    assert len(slow.calls) == 1 and service.superseded == 1 and service.completed == 1
    assert service.superseded + service.completed == service.submitted
    with pytest.raises(RuntimeError, match="shut down"):
        service.submit(skirt_pattern)


def test_local_requests_work_out_the_changed_panels_on_the_worker(qtbot, make_service, skirt_pattern):
    """``local``: the first drape is full; a changed panel re-drapes alone; a new seed or seam set is full again;
    an unchanged pattern costs no drape."""

    service = make_service(lambda: Recorder())
    calls = lambda: service._pipeline.calls if service._pipeline is not None else []  # noqa: E731
    front = skirt_pattern.panel("front")
    wider = replace(skirt_pattern, panels=tuple(
        replace(p, vertices=tuple((x * 1.05, y) for x, y in p.vertices)) if p.name == "front" else p
        for p in skirt_pattern.panels))
    assert wider.panel("front") != front
    for pattern, seed in ((skirt_pattern, 0), (wider, 0), (wider, 0), (wider, 1), (replace(wider, seams=()), 1)):
        with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
            service.submit(pattern, seed=seed, local=True)
    edits = [c["edit"] for c in calls()]
    assert len(edits) == 4  # the unchanged third request was answered with the last result
    assert edits[0] is None and edits[1].panels == ("front",) and edits[2] is None and edits[3] is None


# -- the drape in a process of its own (isolate=True, the app's default) ----------------------------------------
@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory, tiny_pipe):
    folder = tmp_path_factory.mktemp("tiny-weights")
    tiny_pipe.save_pretrained(folder)
    return folder


def test_an_isolated_drape_runs_in_its_own_process_and_matches_the_same_weights_here(qtbot, make_service,
                                                                                     tiny_folder, skirt_pattern):
    from diffgi.pipeline import DrapePipeline

    service = make_service(functools.partial(DrapePipeline.from_pretrained, tiny_folder), isolate=True)
    got = _collect(service)
    assert service.worker_pid is None  # nothing starts before the first request
    with qtbot.waitSignal(service.finished, timeout=60_000) as blocker:
        service.submit(skirt_pattern, seed=3, collide=False)
        with qtbot.waitSignal(service.checked, timeout=60_000) as checked:  # the drape first, its report after
            pass
    request, result = blocker.args
    assert checked.args[0] == request and result.report is checked.args[1]  # checked in the drape process
    assert set(result.report.area_ratio) == set(skirt_pattern.panel_names)
    pid = service.worker_pid
    assert pid is not None and pid != os.getpid() and service._pipeline is None  # no pipeline in this process
    if hasattr(os, "SCHED_IDLE"):  # below every ordinary process: the GUI and the X server preempt it at once
        threads = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        assert len(threads) > 1 and all(os.sched_getscheduler(t) == os.SCHED_IDLE for t in threads)
    assert got["threads"] == [True] and len(got["ready"]) == 1 and "UNetTiny, 256 px" in got["ready"][0]
    here = DrapePipeline.from_pretrained(tiny_folder)(skirt_pattern, seed=3, collide=False)
    assert result.mesh.group_names == here.mesh.group_names
    np.testing.assert_allclose(result.mesh.verts_v3, here.mesh.verts_v3, atol=1e-4)
    # the drape process keeps the last result: an unchanged local request costs no drape, nor another check
    events = []
    service.finished.connect(lambda r, res: events.append(("finished", r, res)))
    with qtbot.waitSignal(service.checked, timeout=TIMEOUT) as checked:
        service.submit(skirt_pattern, seed=3, collide=False, local=True)
    [(_, ran, again)] = events
    assert ran.edit_panels == () and service.worker_pid == pid
    assert again.report == checked.args[1] == result.report


def test_the_drape_process_checks_its_last_drape_when_asked_and_stops_when_told(tiny_folder, skirt_pattern):
    from app.ui.drape_process import ProcessEngine
    from diffgi.pipeline import DrapePipeline

    engine = ProcessEngine(functools.partial(DrapePipeline.from_pretrained, tiny_folder))
    try:
        assert engine.check(lambda description: None) is None  # no drape yet: nothing to check
        _, result = engine.drape(DrapeRequest(1, skirt_pattern, 3, collide=False), lambda description: None)
        assert result.report is None  # sent before it was checked
        engine.stop.set()  # a newer request waits: the check stops between its parts
        with pytest.raises(Superseded):
            engine.check(lambda description: None)
        engine.stop.clear()
        report = engine.check(lambda description: None)
        assert set(report.area_ratio) == set(skirt_pattern.panel_names)
        here = DrapePipeline.from_pretrained(tiny_folder)
        from diffgi.garment.quality import plausibility

        assert report == plausibility(result.mesh, collider=here.collider)  # the same report as made here
    finally:
        engine.close()


class _GatedCollider:
    """A collider stand-in whose inside test (the check's last part) waits for ``gate``."""

    def __init__(self, inner, gate: threading.Event) -> None:
        self.inner, self.gate, self.entered = inner, gate, threading.Event()

    def inside(self, points):
        self.entered.set()
        self.gate.wait(30)
        return self.inner.inside(points)


def test_a_newer_request_stops_the_check_of_the_last_drape(qtbot, make_service, tiny_pipe, skirt_pattern):
    """The drape is shown before it is checked; an edit made while it is checked stops the check (no report for
    that drape) and its own drape and report follow."""
    gate = threading.Event()
    collider = _GatedCollider(tiny_pipe.collider, gate)

    class Gated(Recorder):
        collider = property(lambda self: collider)

    service = make_service(lambda: Gated(tiny_pipe))
    reports, finished = [], []
    service.checked.connect(lambda request, report: reports.append((request.id, report)))
    service.finished.connect(lambda request, result: finished.append((request, result)))
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT) as first:
        service.submit(skirt_pattern, seed=3, collide=False)
    assert collider.entered.wait(20) and service._checking  # its check waits at the inside test
    assert first.args[1].report is None and reports == []
    shorter = replace(skirt_pattern, name="shorter")
    with qtbot.waitSignal(service.checked, timeout=TIMEOUT) as second:
        service.submit(shorter, seed=3, collide=False)
        assert service._engine.stop.is_set()  # the submit asked the check to stop
        gate.set()
    (ran, result), (checked_request, report) = finished[-1], second.args
    assert len(finished) == 2 and ran.id == checked_request.id == 2 and result.report is report is not None
    assert [rid for rid, _ in reports] == [2] and first.args[1].report is None  # the first drape was not checked
    assert service.completed == 2 and service.failed_count == 0


def test_an_isolated_service_coalesces_a_burst_and_survives_a_crashed_process(qtbot, make_service, skirt_pattern):
    service = make_service(pid_pipeline, isolate=True)
    got = _collect(service)
    with qtbot.waitSignal(service.pipeline_ready, timeout=60_000):
        service.warm_up()
    service.warm_up()  # loaded already: answered without a second pipeline_ready
    with qtbot.waitSignal(service.started, timeout=TIMEOUT):
        service.submit(replace(skirt_pattern, name="slow"), seed=0)
    for seed in range(1, 5):  # while the first drapes, each replaces the one before it
        service.submit(skirt_pattern, seed=seed)
    qtbot.waitUntil(lambda: not service.busy and len(got["finished"]) + len(got["failed"]) == 2, timeout=60_000)
    assert not got["failed"] and [r.seed for r, _ in got["finished"]] == [0, 4] and service.superseded == 3
    first_pid = service.worker_pid
    assert got["finished"][-1][1] == ("pid", first_pid, skirt_pattern.name) and first_pid != os.getpid()
    with qtbot.waitSignal(service.failed, timeout=TIMEOUT) as blocker:
        service.submit(replace(skirt_pattern, name="crash"))
    assert "drape process stopped (exit code 3)" in blocker.args[1]
    with qtbot.waitSignal(service.finished, timeout=60_000) as blocker:
        service.submit(skirt_pattern)
    assert blocker.args[1][0] == "pid" and blocker.args[1][1] not in (first_pid, os.getpid())  # a new process
    assert (service.submitted, service.completed, service.failed_count, service.superseded) == (7, 3, 1, 3)
    assert len(got["ready"]) == 2  # one per drape process: the first and the one after the crash


def test_an_isolated_service_reports_weights_it_cannot_load(qtbot, make_service, tmp_path, skirt_pattern):
    from diffgi.pipeline import DrapePipeline

    service = make_service(functools.partial(DrapePipeline.from_pretrained, tmp_path / "missing"), isolate=True)
    with qtbot.waitSignal(service.failed, timeout=60_000) as blocker:
        service.submit(skirt_pattern)
    assert blocker.args[1].startswith("cannot load the drape model") and "missing" in blocker.args[1]


def test_an_isolated_service_needs_a_picklable_factory(qapp):
    with pytest.raises(ValueError, match="picklable"):
        DrapeService(lambda: None, isolate=True)


@pytest.mark.parametrize("choice", ["idle", "nice"])
def test_the_drape_process_lowers_its_own_priority(choice):
    """``lower_priority`` in a fresh process: the idle class on Linux, or niceness when asked (or elsewhere)."""
    import subprocess
    import sys

    # a thread started before the call (as imports start them) is lowered too; one started after inherits
    code = textwrap.dedent("""
        import os, threading
        from app.ui.drape_engine import lower_priority

        def mine():  # this thread's scheduling class (-1 without one) and niceness
            cls = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else -1
            return [cls, os.getpriority(os.PRIO_PROCESS, threading.get_native_id())]

        asked, told, seen = threading.Event(), threading.Event(), []
        def early():
            asked.wait(30)
            seen.extend(mine())
            told.set()
        t = threading.Thread(target=early, daemon=True)
        t.start()
        done = lower_priority()
        asked.set()
        told.wait(30)
        later = threading.Thread(target=lambda: seen.extend(mine()))
        later.start()
        later.join()
        print(*mine(), *seen)
        print(done)
    """)
    env = {**os.environ, "DIFFGI_DRAPE_SCHED": choice}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         timeout=60).stdout.splitlines()
    before = os.nice(0)
    values, done = out[0].split(), out[1]
    threads = [values[0:2], values[2:4], values[4:6]]  # (class, niceness): the calling, an earlier, a later thread
    if choice == "idle" and hasattr(os, "SCHED_IDLE"):
        assert done == "SCHED_IDLE" and threads == [[str(os.SCHED_IDLE), str(before)]] * 3
    else:
        from app.ui.drape_engine import DRAPE_NICE

        assert done == f"nice {DRAPE_NICE}"
        assert [int(n) for _, n in threads] == [min(19, before + DRAPE_NICE)] * 3


def test_drape_messages_carry_tensors_by_value():
    """The pipe's own ``send`` would hand a tensor over as shared memory through a resource-sharing thread of the
    sending process; the drape pipe's messages hold their bytes."""
    import multiprocessing

    from app.ui.drape_engine import receive, send

    mine, theirs = multiprocessing.Pipe()
    latent = torch.arange(12.0).reshape(1, 3, 2, 2)
    send(theirs, ("done", {"latent": latent}))
    kind, got = receive(mine)
    assert kind == "done" and torch.equal(got["latent"], latent) and not got["latent"].is_shared()
    theirs.send(("done", {"latent": latent}))  # the pipe's own pickler, for contrast
    assert mine.recv()[1]["latent"].is_shared()
    theirs.close()
    with pytest.raises(EOFError):
        receive(mine)


def test_the_status_line_names_the_samples_averaged(tiny_pipe):
    from app.ui.drape_engine import describe
    from diffgi.pipeline import _with

    assert "samples" not in describe(tiny_pipe)
    assert describe(_with(tiny_pipe, ensemble=3)).endswith(f"{tiny_pipe.config.steps} euler steps, mean of 3 samples")
    assert describe(_with(tiny_pipe, relax=10)).endswith("euler steps, 10 relax steps") and "relax" not in describe(
        tiny_pipe)
    student = _with(tiny_pipe, ensemble=3, student="student", use_student=True)
    student.student = tiny_pipe.generator
    assert describe(student).endswith("px, the student's one evaluation") and "steps" not in describe(student)

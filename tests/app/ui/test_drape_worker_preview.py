"""Progressive drapes in the drape service: a quick preview, then the full drape unless a newer request supersedes it.

On a worker thread and in the drape process; a pipeline of one sample (or ``preview=False``) drapes once.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

pytest.importorskip("PySide6")

import torch  # noqa: E402
from helpers import tiny_drape_pipeline  # noqa: E402

from app.ui.drape_worker import DrapeService  # noqa: E402
from diffgi.garment import templates  # noqa: E402
from diffgi.garment.pattern import Pattern  # noqa: E402
from diffgi.pipeline import _with  # noqa: E402

TIMEOUT = 60_000  # ms


class Tokens:
    """A pipeline stand-in averaging ``ensemble`` samples: answers ``(kind, pattern name, call number)`` at once,
    ``kind`` ``"preview"`` for a one-sample call, and records each call's keyword arguments. A call on a pattern
    named ``hold`` of the kind ``held`` waits for ``gate``."""

    def __init__(self, ensemble: int = 3, held: str = "preview") -> None:
        self.config = SimpleNamespace(ensemble=ensemble)
        self.calls: list[dict] = []
        self.held, self.gate, self.entered = held, threading.Event(), threading.Event()

    def __call__(self, pattern: Pattern, **kwargs):
        kind = "preview" if kwargs.get("ensemble") == 1 else "full"
        self.calls.append({"kind": kind, "name": pattern.name, **kwargs})
        if pattern.name == "hold" and kind == self.held:
            self.entered.set()
            assert self.gate.wait(30)
        return kind, pattern.name, len(self.calls)


class GatedPreviews:
    """A drape-process stand-in (picklable by reference) like :class:`Tokens`, answering ``(kind, pattern name,
    process id)``: the preview of a pattern named ``hold`` waits until the file ``gate`` exists."""

    config = SimpleNamespace(ensemble=3)

    def __init__(self, gate: str) -> None:
        self.gate = Path(gate)

    def __call__(self, pattern: Pattern, **kwargs):
        kind = "preview" if kwargs.get("ensemble") == 1 else "full"
        if pattern.name == "hold" and kind == "preview":
            end = time.monotonic() + 30  # the test makes the file once its next request is in
            while not self.gate.exists() and time.monotonic() < end:
                time.sleep(0.01)
        return kind, pattern.name, os.getpid()


@pytest.fixture(scope="module")
def skirt():
    return templates.make("skirt")


@pytest.fixture
def make_service(qapp):
    threads = torch.get_num_threads()
    made = []

    def make(factory, isolate: bool = False, preview: bool = True) -> DrapeService:
        s = DrapeService(factory, isolate=isolate, preview=preview)
        made.append(s)
        return s

    yield make
    for s in made:
        assert s.shutdown()
    torch.set_num_threads(threads)


def _events(service: DrapeService) -> list[tuple]:
    """``("preview" | "full", request, result)`` in the order the GUI thread received them."""
    got: list[tuple] = []
    service.previewed.connect(lambda r, res: got.append(("preview", r, res)))
    service.finished.connect(lambda r, res: got.append(("full", r, res)))
    return got


def _counts(service: DrapeService) -> tuple[int, int, int, int, int]:
    return (service.submitted, service.completed, service.superseded, service.failed_count, service.previews)


@pytest.fixture(scope="module")
def tiny():
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def three_folder(tmp_path_factory, tiny):
    """The tiny pipeline averaging 3 samples, saved (for the drape process)."""
    folder = tmp_path_factory.mktemp("tiny-3")
    _with(tiny, ensemble=3).save_pretrained(folder)
    return folder


@pytest.mark.parametrize("isolate", [False, True], ids=["thread", "process"])
def test_a_preview_then_the_full_drape_arrive_in_that_order(qtbot, make_service, tiny, three_folder, skirt, isolate):
    from diffgi.pipeline import DrapePipeline

    three = _with(tiny, ensemble=3)
    factory = functools.partial(DrapePipeline.from_pretrained, three_folder) if isolate else (lambda: three)
    service = make_service(factory, isolate=isolate)
    got = _events(service)
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        rid = service.submit(skirt, seed=3, collide=False)
    assert [(kind, r.id, r.preview) for kind, r, _ in got] == [("preview", rid, True), ("full", rid, False)]
    preview, full = got[0][2], got[1][2]
    # the preview is the one-sample drape of the same seed, the full drape the mean of 3 (independent references)
    torch.testing.assert_close(preview.latent, tiny(skirt, seed=3, collide=False).latent, atol=1e-5, rtol=0)
    torch.testing.assert_close(full.latent, three(skirt, seed=3, collide=False).latent, atol=1e-5, rtol=0)
    assert preview.mesh.group_names == full.mesh.group_names == skirt.panel_names
    assert _counts(service) == (1, 1, 0, 0, 1) and not service.busy
    assert (service.worker_pid not in (None, os.getpid())) == isolate


@pytest.mark.parametrize("held", ["preview", "full"])
def test_a_new_request_supersedes_the_full_drape_of_the_one_in_progress(qtbot, make_service, skirt, held):
    """A request submitted while the preview runs: the older request's full drape is never made. While the full
    drape runs: it is not interrupted, and a request pending behind it is superseded as ever."""
    stand_in = Tokens(held=held)
    service = make_service(lambda: stand_in)
    got = _events(service)
    service.submit(Pattern("hold", skirt.panels, skirt.seams))
    assert stand_in.entered.wait(30)
    if held == "preview":
        service.submit(skirt, seed=1)
        with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
            stand_in.gate.set()
        assert [(kind, r.id) for kind, r, _ in got] == [("preview", 1), ("preview", 2), ("full", 2)]
        assert [(c["kind"], c["name"]) for c in stand_in.calls] == [("preview", "hold"), ("preview", "skirt"),
                                                                    ("full", "skirt")]
        assert _counts(service) == (2, 1, 1, 0, 2)
    else:
        service.submit(skirt, seed=1)
        service.submit(skirt, seed=2)  # replaces seed 1 while the first request's full drape runs
        with qtbot.waitSignal(service.finished, timeout=TIMEOUT, check_params_cb=lambda r, _: r.id == 3):
            stand_in.gate.set()
        assert [(kind, r.id) for kind, r, _ in got] == [("preview", 1), ("full", 1), ("preview", 3), ("full", 3)]
        assert [c["seed"] for c in stand_in.calls] == [0, 0, 2, 2]
        assert _counts(service) == (3, 2, 1, 0, 2)
    qtbot.waitUntil(lambda: not service.busy, timeout=TIMEOUT)
    submitted, completed, superseded, failed, _ = _counts(service)
    assert submitted == completed + failed + superseded


def test_a_request_during_the_preview_supersedes_the_full_drape_in_the_drape_process(qtbot, make_service, skirt,
                                                                                     tmp_path):
    gate = tmp_path / "gate"
    service = make_service(functools.partial(GatedPreviews, str(gate)), isolate=True)
    got = _events(service)
    with qtbot.waitSignal(service.started, timeout=TIMEOUT):
        service.submit(Pattern("hold", skirt.panels, skirt.seams))
    service.submit(skirt, seed=1)
    gate.touch()
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        pass
    assert [(kind, r.id, res[:2]) for kind, r, res in got] == [("preview", 1, ("preview", "hold")),
                                                               ("preview", 2, ("preview", "skirt")),
                                                               ("full", 2, ("full", "skirt"))]
    assert got[-1][2][2] not in (None, os.getpid())
    assert _counts(service) == (2, 1, 1, 0, 2)


def test_local_requests_hold_the_preview_and_the_full_drape_to_the_last_full_drape(qtbot, make_service, skirt):
    from dataclasses import replace

    stand_in = Tokens()
    service = make_service(lambda: stand_in)
    wider = replace(skirt, panels=tuple(replace(p, vertices=tuple((x * 1.05, y) for x, y in p.vertices))
                                        if p.name == "front" else p for p in skirt.panels))
    results = []
    for pattern in (skirt, wider, wider):
        with qtbot.waitSignal(service.finished, timeout=TIMEOUT) as done:
            service.submit(pattern, seed=0, local=True)
        results.append(done.args[1])
    calls = stand_in.calls
    assert [c["kind"] for c in calls] == ["preview", "full", "preview", "full"]  # the unchanged third: no drape
    assert calls[0]["edit"] is None and calls[1]["edit"] is None
    for c in calls[2:]:  # both drapes of the edit re-drape the front alone, held to the first FULL drape
        assert c["edit"].panels == ("front",) and c["edit"].previous == results[0] == ("full", "skirt", 2)
    assert results[2] == results[1] and service.previews == 2


@pytest.mark.parametrize("ensemble, preview", [(1, True), (3, False)])
def test_no_preview_for_a_one_sample_pipeline_or_when_turned_off(qtbot, make_service, skirt, ensemble, preview):
    stand_in = Tokens(ensemble=ensemble)
    service = make_service(lambda: stand_in, preview=preview)
    got = _events(service)
    for seed in range(2):
        with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
            service.submit(skirt, seed=seed)
    assert [(kind, r.preview) for kind, r, _ in got] == [("full", False)] * 2
    assert [c["kind"] for c in stand_in.calls] == ["full"] * 2 and all("ensemble" not in c for c in stand_in.calls)
    assert _counts(service) == (2, 2, 0, 0, 0)


class Stoppable:
    """A pipeline stand-in (picklable by reference) that takes ``cancel``: its full drape of a pattern named ``hold``
    waits until ``cancel()`` says stop (at most 30 s) and stops as a pipeline does; every other call answers
    ``(kind, pattern name, process id)`` at once."""

    config = SimpleNamespace(ensemble=3)

    def __call__(self, pattern: Pattern, cancel=None, **kwargs):
        from diffgi.pipeline import DrapeCancelled

        kind = "preview" if kwargs.get("ensemble") == 1 else "full"
        if cancel is not None and cancel():  # as the pipeline: a stop still set at the start stops the drape
            raise DrapeCancelled("stopped at once")
        if pattern.name == "hold" and kind == "full":
            end = time.monotonic() + 30
            while time.monotonic() < end:
                if cancel is not None and cancel():
                    raise DrapeCancelled("stopped")
                time.sleep(0.01)
        return kind, pattern.name, os.getpid()


@pytest.mark.parametrize("isolate", [False, True], ids=["thread", "process"])
def test_a_new_request_stops_the_full_drape_in_progress_of_a_previewed_one(qtbot, make_service, skirt, isolate):
    """The full drape of a request whose preview is shown stops at its next stage boundary when a newer request
    arrives: the newer one's preview does not wait for it."""
    service = make_service(Stoppable, isolate=isolate)
    got = _events(service)
    with qtbot.waitSignal(service.previewed, timeout=TIMEOUT):
        service.submit(Pattern("hold", skirt.panels, skirt.seams))
    qtbot.waitUntil(lambda: service._finishing, timeout=TIMEOUT)  # the full drape of "hold" runs
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        service.submit(skirt, seed=1)
    assert [(kind, r.id, res[1]) for kind, r, res in got] == [("preview", 1, "hold"), ("preview", 2, "skirt"),
                                                              ("full", 2, "skirt")]
    assert _counts(service) == (2, 1, 1, 0, 2) and service.cancelled == 1


def test_a_drape_stops_at_the_stage_its_cancel_says(tiny, skirt):
    from diffgi.pipeline import DrapeCancelled

    calls = []

    def after(n: int):
        return lambda: calls.append(1) or len(calls) >= n

    for n, stage in ((1, "condition"), (2, "sampling"), (3, "decode"), (4, "mesh"), (5, "finish round")):
        calls.clear()
        with pytest.raises(DrapeCancelled, match=f"after its {stage}"):
            tiny(skirt, seed=0, collide=False, relax=2, cancel=after(n))
    calls.clear()
    tiny(skirt, seed=0, collide=False, relax=2, cancel=after(99))
    assert len(calls) == 5  # every boundary asked once (one finish round)


class OnTheWay:
    """A pipeline stand-in (picklable by reference) whose full drape hands out its own preview on the way, as the
    shipped pipeline's does (a student, a preview decoder, ``on_preview``): answers ``(kind, pattern name, process
    id)``, its preview ``("on the way", pattern name, process id)``. Before its preview, a drape of a pattern named
    ``gate`` waits until the file ``OnTheWay.gate`` exists; after it, a drape of one named ``hold`` waits until
    ``cancel()`` says stop (at most 30 s)."""

    config = SimpleNamespace(ensemble=3, use_student=True, resolution=256)
    student = preview = "a stand-in"
    gate = ""

    def __call__(self, pattern: Pattern, student=None, preview_decode=False, cancel=None, on_preview=None,
                 **kwargs):
        from diffgi.pipeline import DrapeCancelled

        kind = "preview" if preview_decode else "full"
        if pattern.name == "gate":
            end = time.monotonic() + 30
            while not Path(self.gate).exists() and time.monotonic() < end:
                time.sleep(0.01)
        if on_preview is not None:
            on_preview(("on the way", pattern.name, os.getpid()))
        end = time.monotonic() + (30 if pattern.name == "hold" else 0)
        while True:
            if cancel is not None and cancel():
                raise DrapeCancelled("stopped")
            if time.monotonic() >= end:
                return kind, pattern.name, os.getpid()
            time.sleep(0.01)


@pytest.mark.parametrize("isolate", [False, True], ids=["thread", "process"])
def test_a_drape_that_previews_on_the_way_is_made_once(qtbot, make_service, skirt, isolate):
    """The preview comes from the full drape itself (no preview drape before it); a newer request stops the rest
    of that drape, as it stops a previewed request's full drape."""
    service = make_service(OnTheWay, isolate=isolate)
    got = _events(service)
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        service.submit(skirt, seed=1)
    assert [(kind, r.id, r.preview, res[0]) for kind, r, res in got] == [("preview", 1, True, "on the way"),
                                                                         ("full", 1, False, "full")]
    assert _counts(service) == (1, 1, 0, 0, 1)
    with qtbot.waitSignal(service.previewed, timeout=TIMEOUT):
        service.submit(Pattern("hold", skirt.panels, skirt.seams))
    qtbot.waitUntil(lambda: service._finishing, timeout=TIMEOUT)  # the rest of the drape of "hold" runs
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        service.submit(skirt, seed=2)
    assert [(kind, r.id, res[1]) for kind, r, res in got[2:]] == [("preview", 2, "hold"), ("preview", 3, "skirt"),
                                                                  ("full", 3, "skirt")]
    assert _counts(service) == (3, 2, 1, 0, 3) and service.cancelled == 1
    assert (got[-1][2][2] != os.getpid()) == isolate


def test_a_request_waiting_when_the_preview_comes_stops_the_rest_of_the_drape(qtbot, make_service, skirt, tmp_path,
                                                                               monkeypatch):
    monkeypatch.setattr(OnTheWay, "gate", str(tmp_path / "gate"))
    service = make_service(OnTheWay)
    got = _events(service)
    with qtbot.waitSignal(service.started, timeout=TIMEOUT):
        service.submit(Pattern("gate", skirt.panels, skirt.seams))
    service.submit(skirt, seed=1)  # waiting when the drape of "gate" hands out its preview
    with qtbot.waitSignal(service.finished, timeout=TIMEOUT):
        (tmp_path / "gate").touch()
    assert [(kind, r.id, res[:2]) for kind, r, res in got] == [("preview", 1, ("on the way", "gate")),
                                                               ("preview", 2, ("on the way", "skirt")),
                                                               ("full", 2, ("full", "skirt"))]
    assert _counts(service) == (2, 1, 1, 0, 2) and service.cancelled == 1

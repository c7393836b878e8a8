"""DiffGI Studio under a burst of edits: event-loop stalls, drapes run per edit, drape latency in the app.

    xvfb-run -a python benchmarks/bench_app.py [--edits 200] [--weights DIR] [--only {burst,progressive}]
        [--progressive-edits 8] [--json] [--busy]

With ``--json`` the last line printed is one JSON object: ``first_drape_ms_p50``, ``first_drape_ms_p95``,
``full_drape_ms_p50``, ``full_drape_ms_p95`` (progressive, preview on), ``stall_ms_max`` (the burst, as the app
runs; ``stall_ms_max_with_stolen`` with the gaps the machine lost time in, ``gui_cpu_ms_max`` the GUI thread's
CPU in its busiest gap), ``device``, ``cpu``, ``threads`` (the drape process's torch threads),
``network_threads`` (its networks'), ``cores`` and ``load1`` (the 1-minute load average at the start) and
``busy_core`` (``--busy``: a busy loop spun one core throughout); a part not run gives ``null``.

Opens the window on the tee (the shipped weights unless ``--weights``), waits
for its first drape, then makes one edit (a shoulder point moves 0.1 mm) per
5 ms timer tick, in bursts of 40 edits with 150 ms pauses so that drapes run
while the next burst is edited. The longest gap between ticks is the longest
time the event loop stalled. Gaps that span showing a drape in the 3D view are
counted apart: that frame is the OpenGL driver's (software Mesa under Xvfb); so are
gaps during which the machine lost time to its hypervisor (``/proc/stat``'s steal,
:mod:`app.ui.stall_meter`), and the GUI thread's own CPU in its busiest gap is printed.
It prints the edits, the drapes the worker ran for them (coalesced, latest
wins), the longest stalls, what one edit costs the GUI thread (the edit and the
repaint it causes, median of 40) and the drape latency: first as the app runs
(the drape in its own process, the 3D view in a native child window), then, as
references in the same run, with the 3D view in the window's own surface and
with the drape on a worker thread of the GUI process. Latency reference: the
same pipeline draping the final pattern directly. Target: no stall over 50 ms.

Progressive drapes: first, with the app as it runs (drape process, native 3D view), one edit at a
time (a shoulder point moves 0.5 mm, the next edit once the full drape and its plausibility report, which the
drape process makes after sending the drape, are shown), the time from the edit to the first drape shown (the
preview), to the full-quality drape shown and to its report shown, p50
over ``--progressive-edits`` edits, with the preview on and, as the reference in the same run, off
(each edit is then draped once, in full): two windows, edited in turn, so that a change in the
machine's load hits both alike. An edit made while nothing drapes is sent at once (the 120 ms debounce holds back
only edits that follow one another within it); both spans include whatever wait the app adds. Target for the
first drape shown: <= 250 ms of drape (the drape's own time is printed beside it).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edits", type=int, default=200)
    parser.add_argument("--weights", type=Path, help="a DrapePipeline folder (default: the shipped weights)")
    parser.add_argument("--only", choices=("burst", "progressive"), help="run one of the two parts")
    parser.add_argument("--progressive-edits", type=int, default=8)
    parser.add_argument("--json", action="store_true", help="end with one JSON line of the figures")
    parser.add_argument("--busy", action="store_true",
                        help="measure beside a CPU job: a busy loop at normal priority spins one core throughout")
    args = parser.parse_args()
    load1 = os.getloadavg()[0]
    if args.busy:
        import atexit
        import subprocess

        spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        atexit.register(spin.kill)
    os.environ.setdefault("DIFFGI_STUDIO_HOME", "/tmp/diffgi-studio-bench")
    os.environ["DIFFGI_STUDIO_NO_PROMPTS"] = "1"
    from PySide6.QtWidgets import QApplication

    from app.ui.drape_engine import network_threads, worker_threads
    from app.ui.main_window import StudioWindow
    from diffgi.pipeline import DrapePipeline

    qapp = QApplication.instance() or QApplication(sys.argv[:1])
    weights = args.weights.resolve() if args.weights is not None else None
    if args.only != "burst":
        factory = functools.partial(DrapePipeline.from_pretrained, weights)
        windows = {on: StudioWindow(factory, preview=on) for on in (True, False)}
        steps = progressive(qapp, windows, args.progressive_edits)
        report_progressive(steps, args.progressive_edits)
    if args.only == "progressive":
        if args.json:
            print(json.dumps(summary(steps, None, load1)))
        return
    pipe = DrapePipeline.from_pretrained(weights)
    results = {}
    modes = (("drape process", True, True), ("3D view in the window's surface (reference)", True, False),
             ("worker thread (reference)", False, True))
    for mode, isolate, native_view in modes:
        factory = functools.partial(DrapePipeline.from_pretrained, weights) if isolate else (lambda: pipe)
        results[mode] = burst(qapp, StudioWindow(factory, isolate=isolate, native_view=native_view), args.edits)
    torch.set_num_threads(worker_threads())
    pipe.network_threads = network_threads()  # as in the drape process
    t0 = time.perf_counter()
    pipe(results["drape process"]["pattern"], seed=0)
    direct = (time.perf_counter() - t0) * 1e3  # the plan of this pattern is cached now: like an unchanged re-drape
    for mode, r in results.items():
        print(f"DiffGI Studio, tee, {args.edits} edits at 5 ms in bursts, {mode}: {r['drapes']} drapes run "
              f"({r['superseded']} superseded requests in all)")
        print(f"  while editing and draping: {r['stalls'].describe()}; target <= 50 ms: "
              f"{'met' if r['stalls'].stall <= 50 else 'missed'}")
        print(f"  an edit costs the GUI thread {r['edit']:.1f} ms (median of 40, the repaint included)")
        print(f"  showing a drape in the 3D view: {', '.join(f'{x:.0f}' for x in r['shows'])} ms")
        print(f"  drape latency in the app: first {r['first']:.0f} ms, after the burst {r['last']:.0f} ms "
              f"({r['last'] / direct:.2f}x the same pipeline called directly, {direct:.0f} ms, plan cached)")
    app_run = results["drape process"]
    for mode, _, _ in modes[1:]:
        ref = results[mode]
        mine, theirs = app_run["stalls"].stall, ref["stalls"].stall
        print(f"as the app runs / {mode}: longest stall {mine:.1f} / {theirs:.1f} ms = {mine / theirs:.2f}x; an edit "
              f"{app_run['edit']:.1f} / {ref['edit']:.1f} ms = {app_run['edit'] / ref['edit']:.2f}x")
    if args.json:
        print(json.dumps(summary(steps if args.only is None else None, app_run, load1)))


def summary(steps: dict[bool, dict] | None, app_run: dict | None, load1: float) -> dict:
    """The figures of a run as one JSON-ready dict (``None`` for a part not run)."""
    from app.ui.drape_engine import network_threads, worker_threads

    on = steps[True] if steps is not None else {}

    def ms(key: str) -> float | None:
        return round(on[key], 1) if key in on else None

    return {"first_drape_ms_p50": ms("first"), "first_drape_ms_p95": ms("first_p95"),
            "full_drape_ms_p50": ms("full"), "full_drape_ms_p95": ms("full_p95"),
            "report_shown_ms_p50": ms("checked"), "preview_own_ms_p50": ms("preview"), "full_own_ms_p50": ms("own"),
            "stall_ms_max": round(app_run["stalls"].stall, 1) if app_run is not None else None,
            "stall_ms_max_with_stolen": round(app_run["stalls"].stall_any, 1) if app_run is not None else None,
            "gui_cpu_ms_max": round(app_run["stalls"].gui_cpu, 1) if app_run is not None else None,
            "device": "cpu", "cpu": _cpu_name(), "threads": worker_threads(), "network_threads": network_threads(),
            "cores": os.cpu_count(), "load1": round(load1, 2), "busy_core": "--busy" in sys.argv}


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def wait_for(qapp, cond, timeout: float) -> None:
    """Run the event loop until ``cond()`` holds; exit after ``timeout`` seconds."""
    end = time.perf_counter() + timeout
    while not cond():
        qapp.processEvents()
        if time.perf_counter() > end:
            raise SystemExit("timed out")
        time.sleep(0.002)


def burst(qapp, w, n_edits: int) -> dict:
    """Edit the tee ``n_edits`` times in bursts; the stalls, drapes and latencies measured."""
    from PySide6.QtCore import QTimer

    from app.model import edits

    w.resize(1400, 800)
    w.show()
    w.new_from_template("tee")

    wait = functools.partial(wait_for, qapp, timeout=180.0)

    wait(lambda: w.last_result is not None and not w.drapes.busy)
    first_ms = w.last_result.timings["total"] * 1e3
    i = w.project.pattern.panel("front").vertices.index((20.0, 62.0))
    from app.ui.stall_meter import TickLog

    done0, shown0, ticks, left = w.drapes.completed, len(w.display_log), TickLog(), [n_edits]

    def tick() -> None:
        ticks.beat()
        if left[0] > 0 and len(ticks) % 70 < 40:  # 40 edits, then 150 ms without (the debounce sends a drape)
            k = n_edits - left[0]
            w.commit(edits.move_vertex(w.project, "front", i, (20.0 + 0.01 * (k + 1), 62.0)), f"edit {k}")
            left[0] -= 1

    timer = QTimer(interval=5, timeout=tick)
    timer.start()
    wait(lambda: left[0] == 0)
    wait(lambda: w.drapes.completed > done0 and len(w.display_log) > shown0 and not w.drapes.busy
         and not w._drape_timer.isActive())
    timer.stop()
    shows = [(s, e) for s, e in w.display_log if s >= ticks.first]
    stalls = ticks.stalls(shows)
    out = {"drapes": w.drapes.completed - done0, "superseded": w.drapes.superseded, "stalls": stalls,
           "shows": [(e - s) * 1e3 for s, e in shows], "first": first_ms,
           "last": w.last_result.timings["total"] * 1e3, "pattern": w.project.pattern}
    cost = []  # one edit and the repaint it causes, on the GUI thread (the drape it asks for comes after the loop)
    for k in range(45):
        t0 = time.perf_counter()
        w.commit(edits.move_vertex(w.project, "front", i, (20.0 - 0.01 * (k + 1), 62.0)), f"cost {k}")
        qapp.processEvents()
        cost.append(time.perf_counter() - t0)
    out["edit"] = float(np.median(cost[5:])) * 1e3
    w.drapes.shutdown()
    w.close()
    return out

def progressive(qapp, windows: dict[bool, object], n_edits: int) -> dict[bool, dict]:
    """Edit the tee ``n_edits`` times in each window (keyed by preview on/off), alternating between them, each edit
    once the last full drape is shown (so a change in the machine's load hits both alike); per window the p50 spans
    from an edit to the first drape shown and to the full drape shown (ms), and the drapes' own times (ms)."""
    from app.model import edits

    shown: dict[bool, list[tuple[str, float, dict]]] = {}  # (kind, when shown, the drape's own timings)
    for on, w in windows.items():
        w.resize(1400, 800)
        w.show()
        w.new_from_template("tee")
        shown[on] = got = []
        w.preview_shown.connect(lambda r, got=got: got.append(("preview", time.perf_counter(), r.timings)))
        w.drape_done.connect(lambda r, got=got: got.append(("full", time.perf_counter(), r.timings)))
        w.drapes.checked.connect(lambda request, report, got=got: got.append(("checked", time.perf_counter(), {})))

    wait = functools.partial(wait_for, qapp, timeout=300.0)

    def settled(on: bool) -> bool:  # the full drape shown and its plausibility report after it
        w, got = windows[on], shown[on]
        return bool(got) and got[-1][0] == "checked" and not w.drapes.busy and not w._drape_timer.isActive()

    for on in windows:
        wait(lambda on=on: settled(on))  # the first drape of the tee (loading the weights, planning the pattern)
    spans = {on: {"first": [], "full": [], "checked": [], "preview": [], "own": [], "stages": []} for on in windows}
    for k in range(n_edits):
        for on, w in windows.items():
            i = w.project.pattern.panel("front").vertices.index((20.0 + 0.05 * k, 62.0))
            shown[on].clear()
            t0 = time.perf_counter()
            w.commit(edits.move_vertex(w.project, "front", i, (20.0 + 0.05 * (k + 1), 62.0)), f"edit {k}")
            wait(lambda on=on: settled(on))
            got, span = shown[on], spans[on]
            full = [g for g in got if g[0] == "full"][-1]
            span["first"].append((got[0][1] - t0) * 1e3)
            span["full"].append((full[1] - t0) * 1e3)
            span["checked"].append((got[-1][1] - t0) * 1e3)
            for kind, _, own in got:
                if kind != "checked":
                    span["preview" if kind == "preview" else "own"].append(own["total"] * 1e3)
            span["stages"].append(full[2])
    out = {}
    for on, w in windows.items():
        stages = spans[on].pop("stages")
        out[on] = {key: float(np.median(v)) if v else float("nan") for key, v in spans[on].items()}
        out[on]["first_p95"] = float(np.percentile(spans[on]["first"], 95))
        out[on]["full_p95"] = float(np.percentile(spans[on]["full"], 95))
        out[on]["stages"] = {k: float(np.median([t.get(k, 0.0) for t in stages])) * 1e3 for k in STAGES}
        out[on]["previews"] = w.drapes.previews
        w.drapes.shutdown()
        w.close()
    return out


STAGES = ("condition", "sampling", "decode", "dms", "relax", "collide")


def report_progressive(steps: dict[bool, dict], n_edits: int) -> None:
    """Print the progressive drapes' spans, preview on against off (the reference, same run)."""
    on, off = steps[True], steps[False]
    print(f"DiffGI Studio, tee, {n_edits} edits one at a time, drape process (p50, from the edit):")
    print(f"  preview on:  edit -> first drape shown {on['first']:.0f} ms (the preview's own time "
          f"{on['preview']:.0f} ms), -> full drape shown {on['full']:.0f} ms (its own time "
          f"{on['own']:.0f} ms), -> its plausibility report shown {on['checked']:.0f} ms; "
          f"{on['previews']} previews")
    print(f"  preview off (reference): edit -> the (full) drape shown {off['full']:.0f} ms (its own time "
          f"{off['own']:.0f} ms)")
    print(f"  first drape shown, on / off: {on['first']:.0f} / {off['first']:.0f} ms = "
          f"{on['first'] / off['first']:.2f}x; "
          f"full drape shown, on / off: {on['full']:.0f} / {off['full']:.0f} ms = {on['full'] / off['full']:.2f}x; "
          f"preview drape target <= 250 ms: {'met' if on['preview'] <= 250 else 'missed'}")
    for on, what in ((True, "after a preview"), (False, "without one")):
        print(f"  the full drape's stages {what} (p50): "
              + ", ".join(f"{k} {steps[on]['stages'][k]:.0f}" for k in STAGES) + " ms")


if __name__ == "__main__":
    main()

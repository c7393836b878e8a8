"""An edit's preview and full drape in the app's drape engine: a preview drape and then the full drape, against one
full drape that hands out its own preview on the way (``on_preview``; what the app does with the shipped weights).

    python benchmarks/bench_preview_on_the_way.py [--edits 20] [--weights DIR] [--family tee]

Each edit changes the sleeve length (a new pattern: each pays for its mesh plans) and is a local edit of the last
full drape, as in the app. Two engines, each with its own pipeline (and store of plans), drape every edit in turn,
the order alternating, so a change in the machine's load hits both alike. Printed: the time from the request to
the preview and to the full drape (p50, p95) of both and their ratio. The drapes are the same both ways (bit for
bit: ``tests/app/ui/test_drape_engine.py``), so the drape error is the shipped pipeline's. The networks run on one
thread, as in the drape process on two cores (:func:`app.ui.drape_engine.network_threads`).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from app.ui.drape_engine import DrapeEngine, DrapeRequest, network_threads, previews_on_the_way, worker_threads
from diffgi.garment import templates
from diffgi.pipeline import DrapePipeline, default_weights

WARM_UP = 2  # edits draped before the figures are taken (the first pays for loading and the body's collider)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--edits", type=int, default=20)
    parser.add_argument("--weights", help="a DrapePipeline folder (default: the shipped one)")
    parser.add_argument("--family", default="tee", choices=templates.FAMILIES)
    args = parser.parse_args()
    if args.edits < 1:
        parser.error("--edits must be at least 1")
    folder = args.weights or str(default_weights() / "drape")
    torch.set_num_threads(worker_threads())

    def load() -> DrapePipeline:
        pipe = DrapePipeline.from_pretrained(folder)
        pipe.network_threads = network_threads()
        return pipe

    two, one = DrapeEngine(load), DrapeEngine(load)
    if not previews_on_the_way(one.load()[0]):
        parser.error(f"{folder}: its full drape cannot hand out a preview (it needs a student and a preview decoder)")
    two.load()
    base = templates.Design()
    edits = [templates.make(args.family, design=dataclasses.replace(base, sleeve_length=base.sleeve_length - 0.5 * k))
             for k in range(args.edits + WARM_UP)]
    times: dict[str, list[tuple[float, float]]] = {"two drapes": [], "one drape": []}
    for k, pattern in enumerate(edits):
        order = (("two drapes", two), ("one drape", one))
        for way, engine in order if k % 2 else order[::-1]:
            seen: list[float] = []
            t0 = time.perf_counter()
            request = DrapeRequest(k, pattern, 0, local=True, preview=True)
            if way == "two drapes":
                engine.drape(request)
                seen.append(time.perf_counter())
                engine.drape(dataclasses.replace(request, preview=False))
            else:
                engine.drape(request, on_preview=lambda ran, made, seen=seen: seen.append(time.perf_counter()))
            if k >= WARM_UP:
                times[way].append(((seen[0] - t0) * 1e3, (time.perf_counter() - t0) * 1e3))
    print(f"{args.family}, {args.edits} sleeve edits, each a local edit of the last full drape; networks on "
          f"{network_threads()} thread(s), the rest on {worker_threads()}")
    got = {}
    for way, series in times.items():
        a = np.array(series)
        got[way] = p = (np.median(a[:, 0]), np.percentile(a[:, 0], 95), np.median(a[:, 1]), np.percentile(a[:, 1], 95))
        print(f"  {way:10s}: preview p50 {p[0]:6.0f} ms  p95 {p[1]:6.0f} ms;  full drape p50 {p[2]:6.0f} ms  "
              f"p95 {p[3]:6.0f} ms")
    a, b = got["one drape"], got["two drapes"]
    print(f"one drape / two drapes: preview {a[0] / b[0]:.2f}x, full drape {a[2] / b[2]:.2f}x (p50)")


if __name__ == "__main__":
    main()

"""Each stage of a drape at 1 and at 2 intra-op threads, on a quiet machine and beside a CPU job on another core.

    python benchmarks/bench_threads.py [--runs 4] [--family tee] [--threads 1,2] [--runtime onnx]

Drapes a template pattern with the shipped weights ``--runs`` times per setting (seeds 0..runs-1), the settings
taken in turn run by run, first on the quiet machine and then while a second process spins one core (a busy loop
at normal priority, what another program's CPU job does), and prints each stage's median per setting, with the
ratio of each thread count's total to the first one's in the same condition. The stages are the pipeline's own
timings (condition, sampling, decode, DMS, smoothing, relax, push-out). It is what the drape process's thread
setting (``DIFFGI_DRAPE_THREADS``, default every core but the GUI's) is chosen from.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

import numpy as np
import torch

from diffgi.garment import templates
from diffgi.pipeline import DrapePipeline

STAGES = ("condition", "sampling", "decode", "dms", "smooth", "relax", "collide", "total")


def series(pipe: DrapePipeline, pattern, threads: list[int], runs: int) -> dict[int, dict[str, float]]:
    """The median (ms) of every stage per thread count, the counts taken in turn run by run."""
    got: dict[int, list[dict]] = {n: [] for n in threads}
    for s in range(runs):
        for n in threads:
            torch.set_num_threads(n)
            got[n].append(pipe(pattern, seed=s).timings)
    return {n: {k: float(np.median([t.get(k, 0.0) for t in ts])) * 1e3 for k in STAGES} for n, ts in got.items()}


def report(what: str, table: dict[int, dict[str, float]]) -> None:
    first = next(iter(table))
    print(what)
    print("  threads " + "".join(f"{k:>10s}" for k in STAGES) + "  total vs " + str(first))
    for n, row in table.items():
        print(f"  {n:7d} " + "".join(f"{row[k]:10.0f}" for k in STAGES)
              + f"  {row['total'] / table[first]['total']:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--family", default="tee", choices=templates.FAMILIES)
    parser.add_argument("--threads", default="1,2", help="thread counts to compare (default 1,2)")
    parser.add_argument("--runtime", default="onnx", choices=("onnx", "torch"))
    args = parser.parse_args()
    threads = [int(n) for n in args.threads.split(",")]
    pipe = DrapePipeline.from_pretrained(runtime=args.runtime)
    pattern = templates.make(args.family)
    for n in threads:  # warm-up: the plan, the finish and a session per thread count
        torch.set_num_threads(n)
        pipe(pattern, seed=0)
    head = f"DrapePipeline, {args.family}, shipped weights, runtime {pipe.runtime.name}, {args.runs} runs per setting"
    report(f"{head}; quiet machine (ms, median)", series(pipe, pattern, threads, args.runs))
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        report(f"{head}; a busy loop on another core (ms, median)", series(pipe, pattern, threads, args.runs))
    finally:
        busy.kill()
        busy.wait()


if __name__ == "__main__":
    main()

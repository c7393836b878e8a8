"""End-to-end DrapePipeline latency on this machine's CPU: p50/p95 and the time of each stage.

    python benchmarks/bench_pipeline.py [--runs 20] [--weights DIR] [--family tee] [--runtimes onnx,torch]
        [--threads N]

Drapes a template pattern ``--runs`` times (seeds 0..runs-1) with the default
layout (UNet-Tiny + the small VAE; the shipped weights when present, random
weights of the same layout otherwise: the cost is the same) and prints the
50th and 95th percentile and the median of each stage (condition, sampling,
decode, DMS, weld, smoothing, relax, push-out). The DMS topology and the weld of a pattern are planned
once and kept; a second series drapes a different pattern (a sleeve edit)
every run, so each pays for its plan. Reference: the small VAE's decode alone, measured in the
same run. Each runtime of ``--runtimes`` (diffgi.runtime: ONNX Runtime, torch) drapes in turn, run by run, and
the p50s are compared with the last one's. Target: p50 <= 0.25 s.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch
from _timing import median_ms

from diffgi.garment import templates
from diffgi.models.unet import unet_from_preset
from diffgi.models.vae import DiffGIVAE
from diffgi.pipeline import DrapePipeline, PipelineConfig, default_weights


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--weights", help="a DrapePipeline folder (default: the shipped one, else random weights)")
    parser.add_argument("--family", default="tee", choices=templates.FAMILIES)
    parser.add_argument("--no-weld", action="store_true")
    parser.add_argument("--runtimes", default="onnx,torch",
                        help="what runs the networks, each measured in turn, run by run (default onnx,torch)")
    parser.add_argument("--threads", type=int, help="torch (and ONNX Runtime) intra-op threads")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    folder = args.weights or (default_weights() / "drape")
    runtimes = [r.strip() for r in args.runtimes.split(",") if r.strip()]
    pipes = {}
    for rt in runtimes:
        try:
            pipes[rt], what = DrapePipeline.from_pretrained(folder, runtime=rt), f"weights {folder}"
        except FileNotFoundError:
            torch.manual_seed(0)
            pipes[rt] = DrapePipeline(DiffGIVAE("small"), unet_from_preset("UNet-Tiny"), PipelineConfig("occupancy"))
            what = "random weights (no shipped weights yet)"
    pattern = templates.make(args.family)
    weld = not args.no_weld
    for pipe in pipes.values():
        pipe(pattern, seed=0, weld=weld)  # warm-up
    results = {rt: [] for rt in pipes}
    for s in range(args.runs):  # run by run, so that a change in the machine's load hits every runtime alike
        for rt, pipe in pipes.items():
            results[rt].append(pipe(pattern, seed=s, weld=weld))
    # a new pattern every run (an edit): the mesh plan (DMS topology + weld) is made afresh each time
    base = templates.Design()
    edits = [templates.make(args.family, design=dataclasses.replace(base, sleeve_length=base.sleeve_length - 0.3 * k))
             for k in range(1, args.runs + 1)]
    cold = {rt: [] for rt in pipes}
    for p in edits:
        for rt, pipe in pipes.items():
            cold[rt].append(pipe(p, seed=0, weld=weld).timings["total"] * 1e3)
    p50s = {}
    for rt, pipe in pipes.items():
        actual = pipe.runtime.name + (f" (asked for {rt}: {pipe.runtime.reason})" if pipe.runtime.name != rt else "")
        p50s[rt] = report(pipe, results[rt], np.array(cold[rt]), pattern, args, f"{what}, runtime {actual}")
    if len(p50s) > 1:
        ref = runtimes[-1]
        print("  p50 against " + ref + ": " + ", ".join(f"{rt} {p50s[rt]:.0f} / {p50s[ref]:.0f} ms = "
                                                      f"{p50s[rt] / p50s[ref]:.2f}x" for rt in runtimes[:-1]))


def report(pipe: DrapePipeline, results: list, cold: np.ndarray, pattern, args, what: str) -> float:
    """Print one pipeline's series; returns its p50 (ms)."""
    total = np.array([r.timings["total"] for r in results]) * 1e3
    h = pipe.config.resolution // 8
    decode_ref = median_ms(lambda: pipe._decode(torch.zeros(1, 4, h, h)), 5)
    print(f"DrapePipeline, {args.family} ({len(pattern.panels)} panels), {what}; torch threads "
          f"{torch.get_num_threads()}; {pipe.config.steps} {pipe.config.method} steps, ensemble "
          f"{pipe.config.ensemble}; {args.runs} runs")
    p50, p95 = np.percentile(total, [50, 95])
    print(f"  total  p50 {p50:7.1f} ms  p95 {p95:7.1f} ms  = {p50 / decode_ref:.2f}x the decode alone "
          f"({decode_ref:.1f} ms); target p50 <= 250 ms: {'met' if p50 <= 250 else 'missed'}")
    for stage in ("condition", "sampling", "decode", "dms", "weld", "smooth", "relax", "collide"):
        ms = np.median([r.timings.get(stage, 0.0) for r in results]) * 1e3
        print(f"  {stage:9s} median {ms:7.1f} ms  ({ms / np.median(total):5.1%})")
    c50, c95 = np.percentile(cold, [50, 95])
    print(f"  a new pattern every run (sleeve edits; DMS + weld planned afresh): p50 {c50:7.1f} ms  p95 {c95:7.1f} ms")
    gaps = [r.seam_gap.max() for r in results if len(r.seam_gap)]
    if gaps:
        print(f"  seam gap before welding: max {max(gaps) * 1e3:.1f} mm; after welding: 0 by construction")
    return float(p50)


if __name__ == "__main__":
    main()

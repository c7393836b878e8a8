"""End-to-end DrapePipeline latency on this machine's CPU: p50/p95 and the time of each stage.

    python benchmarks/bench_pipeline.py [--runs 20] [--weights DIR] [--family tee]

Drapes a template pattern ``--runs`` times (seeds 0..runs-1) with the default
layout (UNet-Tiny + the small VAE; the shipped weights when present, random
weights of the same layout otherwise: the cost is the same) and prints the
50th and 95th percentile and the median of each stage (condition, sampling,
decode, DMS, weld, smoothing, relax, push-out). The DMS topology and the weld of a pattern are planned
once and kept; a second series drapes a different pattern (a sleeve edit)
every run, so each pays for its plan. Reference: the small VAE's decode alone, measured in the
same run. Target: p50 <= 0.25 s.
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
    args = parser.parse_args()
    folder = args.weights or (default_weights() / "drape")
    try:
        pipe, what = DrapePipeline.from_pretrained(folder), f"weights {folder}"
    except FileNotFoundError:
        torch.manual_seed(0)
        pipe = DrapePipeline(DiffGIVAE("small"), unet_from_preset("UNet-Tiny"), PipelineConfig("occupancy"))
        what = "random weights (no shipped weights yet)"
    pattern = templates.make(args.family)
    pipe(pattern, seed=0, weld=not args.no_weld)  # warm-up
    results = [pipe(pattern, seed=s, weld=not args.no_weld) for s in range(args.runs)]
    # a new pattern every run (an edit): the mesh plan (DMS topology + weld) is made afresh each time
    base = templates.Design()
    edits = [templates.make(args.family, design=dataclasses.replace(base, sleeve_length=base.sleeve_length - 0.3 * k))
             for k in range(1, args.runs + 1)]
    cold = np.array([pipe(p, seed=0, weld=not args.no_weld).timings["total"] for p in edits]) * 1e3
    total = np.array([r.timings["total"] for r in results]) * 1e3
    h = pipe.config.resolution // 8
    decode_ref = median_ms(lambda: pipe._decode(torch.zeros(1, 4, h, h)), 5)
    print(f"DrapePipeline, {args.family} ({len(pattern.panels)} panels), {what}; torch threads "
          f"{torch.get_num_threads()}; {pipe.config.steps} {pipe.config.method} steps; {args.runs} runs")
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


if __name__ == "__main__":
    main()

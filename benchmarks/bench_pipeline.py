"""End-to-end DrapePipeline latency on this machine's CPU: p50/p95 and the time of each stage.

    python benchmarks/bench_pipeline.py [--runs 20] [--weights DIR] [--family tee] [--runtimes onnx,torch]
        [--threads N] [--latents student,sample] [--finishes coarse,coarse-inner,coarse-preview,full] [--preview]
        [--error-data DIR [--error-limit N]]

Drapes a template pattern ``--runs`` times (seeds 0..runs-1) with the default
layout (UNet-Tiny + the small VAE; the shipped weights when present, random
weights of the same layout otherwise: the cost is the same) and prints the
50th and 95th percentile and the median of each stage (condition, sampling,
decode, DMS, weld, smoothing, relax, push-out). The DMS topology and the weld of a pattern are planned
once and kept; a second series drapes a different pattern (a sleeve edit)
every run, so each pays for its plan. Reference: the small VAE's decode alone, measured in the
same run. Each runtime of ``--runtimes`` (diffgi.runtime: ONNX Runtime, torch) drapes in turn, run by run, and
the p50s are compared with the last one's. ``--finishes coarse,coarse-inner,full`` drapes each runtime's pipeline
once a run per finish: with its own (``coarse``: first on the mesh at ``resolution / finish_coarsen``, then
``fine_relax`` steps of ``fine_inner`` conjugate-gradient iterations on the full mesh), with the fine steps at the
coarse pass's ``relax_inner`` (``coarse-inner``, ``fine_inner = 0``), with the coarse pass from the preview
decoder's positions while the full decode runs beside it (``coarse-preview``, ``coarse_decode = "preview"``) and with
the whole finish on the full mesh (``full``, ``finish_coarsen = 1``). Target: p50 <= 0.25 s.

``--preview``: the routes of the app's preview of a local edit (one sample, no relax; a sleeve edit of one full
drape every run, so each pays for its mesh plan), run by run against the preview as it was before (the plan made
after the decode, the mesh at full resolution, 4 steps): the plan made ahead on a background thread, the mesh at
half the resolution, 2 sampler steps, and the decode of the edited cells' windows alone or (a pipeline with a
preview decoder, :mod:`diffgi.models.preview_decoder`) the decode by the preview decoder, and (a pipeline with a
student, ``training/train_student.py``) the latent from the student in one evaluation. With ``--error-data DIR``
(a drape dataset) each route's drape error on its test split is measured too
(``training.drape_eval.evaluate_drape``; minutes), so no route buys speed with unseen quality loss.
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
    parser.add_argument("--latents", default="",
                        help="student,sample: each runtime's drapes with the latent from the pipeline's student and "
                             "sampled, run by run (default: the pipeline's own way)")
    parser.add_argument("--finishes", default="",
                        help="coarse,coarse-inner,coarse-preview,full: each runtime's drapes with the pipeline's "
                             "finish (coarse first, as pipeline.json says), with its fine steps at relax_inner, with "
                             "the coarse pass from the preview decoder's positions and with the whole finish on the "
                             "full mesh, run by run")
    parser.add_argument("--preview", action="store_true", help="the routes of the app's preview, against today's")
    parser.add_argument("--error-data", help="with --preview: a drape dataset; each route's error on its test split")
    parser.add_argument("--error-limit", type=int, default=0, help="garments of the test split scored (0: all)")
    parser.add_argument("--held-out", default="outfit", help="tags held out of training (the test split's rule)")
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
    if args.preview:
        preview_routes(pipes[runtimes[0]], folder, pattern, args)
        return
    weld = not args.no_weld
    ways = [w.strip() for w in args.latents.split(",") if w.strip()]
    if any(w not in ("student", "sample") for w in ways):
        parser.error(f"--latents {args.latents!r}: give student, sample or both")
    if ways:  # each runtime's pipeline once per way of making the latent
        pipes = {f"{rt}, {w}": _Way(p, w == "student") for rt, p in pipes.items() for w in ways}
        runtimes = list(pipes)
    finishes = [f.strip() for f in args.finishes.split(",") if f.strip()]
    if any(f not in FINISHES for f in finishes):
        parser.error(f"--finishes {args.finishes!r}: give some of {', '.join(FINISHES)}")
    if finishes:  # each pipeline once per finish: a copy of it for the other finishes
        pipes = {f"{rt}, {f} finish": _with_finish(p, **FINISHES[f]) for rt, p in pipes.items() for f in finishes}
        runtimes = list(pipes)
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
        asked = rt.split(",")[0]
        actual = pipe.runtime.name + (f" (asked for {asked}: {pipe.runtime.reason})" if pipe.runtime.name != asked
                                      else "") + rt[len(asked):]
        p50s[rt] = report(pipe, results[rt], np.array(cold[rt]), pattern, args, f"{what}, runtime {actual}")
    if len(p50s) > 1:
        ref = runtimes[-1]
        print("  p50 against " + ref + ": " + ", ".join(f"{rt} {p50s[rt]:.0f} / {p50s[ref]:.0f} ms = "
                                                      f"{p50s[rt] / p50s[ref]:.2f}x" for rt in runtimes[:-1]))


# (name, plan ahead, mesh resolution divisor, sampler steps or None for the pipeline's, region decode, student); the
# first is the reference
PREVIEW_ROUTES = (
    ("before: plan after the decode, full mesh", False, 1, None, "", False),
    ("plan made ahead", True, 1, None, "", False),
    ("plan ahead + mesh at half resolution", True, 2, None, "", False),
    ("plan ahead + half-resolution mesh + 2 steps", True, 2, 2, "", False),
    ("... + region decode (no preview decoder)", True, 2, 2, "region", False),
    ("... + the preview decoder instead", True, 2, 2, "preview", False),
    ("... + the student instead of 2 steps (the app)", True, 2, None, "preview", True),
)


def preview_routes(pipe: DrapePipeline, folder, pattern, args) -> None:
    """Time (and with ``--error-data`` score) each of :data:`PREVIEW_ROUTES` on sleeve edits of one full drape (kept
    for edits), run by run."""
    from diffgi.pipeline import Edit, _with

    base = templates.Design()
    r = pipe.config.resolution
    routes = [r for r in PREVIEW_ROUTES if (r[4] != "preview" or pipe.preview is not None)
              and (not r[5] or pipe.student is not None)]
    pipes = []
    for _, ahead, *_ in routes:
        p = _with(pipe)
        p.__dict__.pop("_plan_ahead", None)  # each route its own store of plans
        p.plan_ahead = ahead
        pipes.append(p)
    first = pipes[-1](pattern, seed=0, keep_for_edits=True)
    sleeves = tuple(n for n in pattern.panel_names if "sleeve" in n)
    times: list[list[float]] = [[] for _ in routes]
    stages: list[list[dict]] = [[] for _ in routes]
    for k in range(args.runs + 1):  # a new pattern every run; the first run warms every route up, untimed
        edited = templates.make(args.family,
                                design=dataclasses.replace(base, sleeve_length=base.sleeve_length - 0.3 * (k + 1)))
        for i, ((_, _, div, steps, decode, student), p) in enumerate(zip(routes, pipes, strict=True)):
            got = p(edited, seed=0, edit=Edit(first, sleeves) if sleeves else None, ensemble=1, relax=0,
                    mesh_resolution=r // div, steps=steps, region_decode=decode == "region",
                    preview_decode=decode == "preview", student=student)
            if k > 0:
                times[i].append(got.timings["total"] * 1e3)
                stages[i].append(got.timings)
    print(f"Preview of a local edit ({args.family}, a sleeve edit every run, one sample, no relax), runtime "
          f"{pipe.runtime.name}, torch threads {torch.get_num_threads()}, network threads {pipe.network_threads}; "
          f"{args.runs} runs")
    ref = float(np.median(times[0]))
    errors = preview_errors(folder, args, routes) if args.error_data else [None] * len(routes)
    for (name, *_), t, st, err in zip(routes, times, stages, errors, strict=True):
        p50, p95 = np.percentile(t, [50, 95])
        parts = ", ".join(f"{s} {np.median([x.get(s, 0.0) for x in st]) * 1e3:.0f}"
                          for s in ("condition", "sampling", "decode", "dms", "smooth", "collide"))
        e = "" if err is None else f"; test vertex error {err[0]:.3f} cm (p95 {err[1]:.3f}), plausible {err[2]:.0%}"
        print(f"  {name:48s} p50 {p50:6.0f} ms  p95 {p95:6.0f} ms  = {p50 / ref:.2f}x  ({parts} ms){e}")
    print("  target: an edit's first drape <= 250 ms")


def preview_errors(folder, args, routes) -> list[tuple[float, float, float]]:
    """Each preview route's drape error on the test split: (mean, p95 vertex error in cm, share plausible)."""
    from training.drape_eval import evaluate_drape

    tags = tuple(t for t in args.held_out.split(",") if t)
    out: dict[tuple, tuple[float, float, float]] = {}
    resolution = DrapePipeline.from_pretrained(folder).config.resolution
    rows = []
    for _, _, div, steps, decode, student in routes:  # planning ahead changes no drape; the region decode: edits only
        key = (div, steps, decode == "preview", student)
        if key not in out:
            means, _ = evaluate_drape(folder, args.error_data, "test", args.error_limit, steps=steps, samples=20000,
                                      progress=False, ensemble=1, relax=0, mesh_resolution=resolution // div,
                                      preview_decode=key[2], student=student, tags=tags)
            out[key] = (means["vertex error (cm)"], means["p95 vertex error (cm)"], means["plausible"])
        rows.append(out[key])
    return rows


# the finishes of --finishes: the pipeline's own, its fine steps at the coarse pass's iterations, the whole finish
FINISHES = {"coarse": {}, "coarse-inner": {"fine_inner": 0}, "coarse-preview": {"coarse_decode": "preview"},
            "full": {"finish_coarsen": 1}}


def _with_finish(pipe, **changes):
    """``pipe`` itself, or (``changes`` to its config) a pipeline like it, sharing its networks and body."""
    from diffgi.pipeline import _with

    if not changes:
        return pipe
    inner = pipe._pipe if isinstance(pipe, _Way) else pipe
    other = _with(inner, **changes)
    other.__dict__.pop("_plan_ahead", None)  # its own store of plans: a new pattern costs each finish its own
    return _Way(other, pipe._student) if isinstance(pipe, _Way) else other


class _Way:
    """A pipeline called with its latent made one way (``student`` or sampled); its other attributes its own."""

    def __init__(self, pipe: DrapePipeline, student: bool) -> None:
        self._pipe, self._student = pipe, student

    def __call__(self, *args, **kwargs):
        return self._pipe(*args, student=self._student, **kwargs)

    def __getattr__(self, name: str):
        return getattr(self._pipe, name)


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

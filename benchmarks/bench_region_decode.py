"""The preview of a local edit decoded in the window of the re-sampled latent cells, against the whole decode.

    python benchmarks/bench_region_decode.py [--weights DIR] [--families tee,dress,trousers] [--threads 1]

For each template pattern and each of its panels: a drape kept for edits (one sample, no relax), then an edit of
that panel (one corner moves 0.5 mm inward) previewed as the app does (one sample, no relax, the mesh at half
resolution), once with the whole decode and once with the region decode (``DrapePipeline(region_decode=True)``,
:mod:`diffgi.models.region_decode`), run by run. Prints per panel the share of the latent the window covers, the
decode time of both and their ratio, and how far the region preview's vertices lie from the whole decode's (mean,
p95 and largest, mm), beside how far the edit moved the panel's pixels from the drape before it (the scale of
the change).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

from diffgi.garment import templates
from diffgi.garment.layout import keep_layout
from diffgi.pipeline import DrapePipeline, Edit, default_weights


def moved_corner(pattern, panel: str, by_cm: float = 0.05):
    """The pattern with the second corner of ``panel`` moved ``by_cm`` toward the panel's centre (inward, so that
    the edit keeps the layout and is a local one)."""
    p = pattern.panel(panel)
    verts = list(p.vertices)
    x, y = verts[1]
    cx, cy = np.mean(np.asarray(verts, dtype=np.float64), axis=0)
    d = np.hypot(cx - x, cy - y)
    verts[1] = (x + by_cm * (cx - x) / d, y + by_cm * (cy - y) / d)
    return dataclasses.replace(pattern, panels=tuple(dataclasses.replace(q, vertices=tuple(verts))
                                                     if q.name == panel else q for q in pattern.panels))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", help="a DrapePipeline folder (default: the shipped one)")
    parser.add_argument("--families", default="tee,dress,trousers")
    parser.add_argument("--threads", type=int, default=1, help="torch and ONNX Runtime threads (default 1)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    pipe = DrapePipeline.from_pretrained(args.weights or default_weights() / "drape")
    pipe.network_threads = args.threads
    r = pipe.config.resolution
    quick = {"ensemble": 1, "relax": 0, "mesh_resolution": r // 2, "collide": False}
    print(f"Region decode of a local edit's preview; runtime {pipe.runtime.name} for the whole decode, torch for the "
          f"region; {args.threads} thread(s)")
    print(f"{'pattern / panel':28s} {'window':>7s} {'whole ms':>9s} {'region ms':>9s} {'ratio':>6s} "
          f"{'off mean':>9s} {'p95':>6s} {'max':>6s} {'edit moved':>10s}  (mm)")
    ratios, offs = [], []
    for family in [f.strip() for f in args.families.split(",") if f.strip()]:
        pattern = templates.make(family)
        before = pipe(pattern, seed=0, keep_for_edits=True, **quick)
        for k, panel in enumerate(pattern.panel_names):
            edited = moved_corner(pattern, panel)
            edit = Edit(before, (panel,))
            whole = pipe(edited, seed=0, edit=edit, **quick)
            region = pipe(edited, seed=0, edit=edit, region_decode=True, **quick)
            _, _, chart, _ = pipe.condition(edited, before.layout)
            window = pipe._windows(pipe.edit_mask([chart, before.gi.chart], [k]), edit)
            share = 1.0 if window is None else sum((b - a) * (e - c) for (a, b), (c, e) in window) / (r // 8) ** 2
            off = np.linalg.norm(region.mesh.verts_v3 - whole.mesh.verts_v3, axis=1) * 1e3
            px = chart == k  # the edited panel's pixels: how far the edit moved them (the whole decode)
            moved = np.linalg.norm(whole.gi.position[:, px] - before.gi.position[:, px], axis=0).mean() * 1e3
            tw, tr = whole.timings["decode"] * 1e3, region.timings["decode"] * 1e3
            note = ("  (the edit leaves the layout: a full drape)" if keep_layout(before.layout, edited) is None
                    else "  (decoded whole: the window is most of the latent)" if window is None else "")
            print(f"{family + ' / ' + panel:28s} {share:7.0%} {tw:9.0f} {tr:9.0f} {tr / tw:6.2f} {off.mean():9.2f} "
                  f"{np.percentile(off, 95):6.2f} {off.max():6.2f} {moved:10.2f}{note}")
            if not note:
                ratios.append(tr / tw)
                offs.append(off.mean())
    if ratios:
        print(f"median over the region-decoded panels: decode {np.median(ratios):.2f}x the whole one, vertices "
              f"{np.median(offs):.2f} mm from the whole decode's")


if __name__ == "__main__":
    main()

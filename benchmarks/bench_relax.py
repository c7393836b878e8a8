"""The isometric relax of a drape: the shipped inexact solve against exact sparse-LU solves, same run.

    python benchmarks/bench_relax.py [--family tee] [--steps 10] [--repeats 5]

Drapes a template pattern with the shipped weights (random weights of the same
layout when there are none: the mesh is then as large, the numbers as
meaningful for the cost) without the relax, then relaxes the welded mesh two
ways from the same start:

- ``EdgeRelax`` (what the pipeline runs): each global step a few warm-started
  conjugate-gradient iterations;
- the reference: the same local-global steps (``EdgeRelax``'s own) with every
  global step solved exactly by a SciPy sparse LU factorisation (made once,
  like the pipeline's kept relax), at the same anchor.

It prints the build and relax times of both, their ratio, how far the two
results lie apart and the edges' median ``|length / rest - 1|`` before and after.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from scipy.sparse.linalg import splu

from diffgi.garment import templates
from diffgi.models.unet import unet_from_preset
from diffgi.models.vae import DiffGIVAE
from diffgi.pipeline import DrapePipeline, PipelineConfig, default_weights
from diffgi.relax import EdgeRelax, stretch


class ExactRelax(EdgeRelax):
    """The reference: :class:`EdgeRelax`'s own local-global steps, each global step an exact sparse LU solve."""

    def __init__(self, mesh, anchor: float) -> None:
        super().__init__(mesh, anchor)
        self._lu = splu(self.system.tocsc(), permc_spec="MMD_AT_PLUS_A")

    def _solve(self, b, x):
        return torch.from_numpy(self._lu.solve(b.double().numpy()).astype(np.float32))


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t0) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="tee", choices=templates.FAMILIES)
    parser.add_argument("--steps", type=int, help="relax steps (default: the shipped pipeline's, else 10)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    try:
        pipe, what = DrapePipeline.from_pretrained(default_weights() / "drape"), "shipped weights"
    except FileNotFoundError:
        torch.manual_seed(0)
        pipe = DrapePipeline(DiffGIVAE("small"), unet_from_preset("UNet-Tiny"), PipelineConfig("occupancy"))
        what = "random weights"
    steps = args.steps or pipe.config.relax or 10
    anchor = pipe.config.relax_anchor
    mesh = pipe(templates.make(args.family), seed=0, relax=0, collide=False).mesh
    x0 = mesh.verts_v3
    fast, fast_build = _timed(lambda: EdgeRelax(mesh, anchor))
    exact, exact_build = _timed(lambda: ExactRelax(mesh, anchor))
    runs_fast = [_timed(lambda: fast(x0, steps)) for _ in range(args.repeats)]
    runs_exact = [_timed(lambda: exact(x0, steps)) for _ in range(max(1, args.repeats // 2))]
    t_fast, t_exact = np.median([t for _, t in runs_fast]), np.median([t for _, t in runs_exact])
    x_fast, x_exact = runs_fast[0][0], runs_exact[0][0]

    def off(x: np.ndarray) -> float:
        return float(np.median(np.abs(stretch(x, fast.edges_e2, fast.rest_e) - 1)))

    print(f"isometric relax of a {args.family} drape ({what}; {len(x0)} vertices, {len(fast.edges_e2)} edges), "
          f"{steps} steps, anchor {anchor:g}; torch threads {torch.get_num_threads()}")
    print(f"  EdgeRelax (CG, {fast.inner} iterations a step): build {fast_build:7.1f} ms, relax {t_fast:7.1f} ms")
    print(f"  exact LU reference:                 build {exact_build:7.1f} ms, relax {t_exact:7.1f} ms")
    print(f"  build + relax: {fast_build + t_fast:.1f} ms against {exact_build + t_exact:.1f} ms "
          f"= {(fast_build + t_fast) / (exact_build + t_exact):.2f}x the reference")
    gap = np.linalg.norm(x_fast - x_exact, axis=1)
    moved = np.linalg.norm(x_exact - x0, axis=1)
    print(f"  the two results apart: mean {gap.mean() * 1e3:.2f} mm, max {gap.max() * 1e3:.2f} mm "
          f"(the reference moved the vertices {moved.mean() * 1e3:.2f} mm on average)")
    print(f"  median |length / rest - 1|: before {off(x0):.4f}, EdgeRelax {off(x_fast):.4f}, exact {off(x_exact):.4f}")


if __name__ == "__main__":
    main()

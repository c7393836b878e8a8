"""The isometric relax of a drape: the shipped inexact solve against the same solve in torch and exact sparse-LU
solves, same run.

    python benchmarks/bench_relax.py [--family tee] [--steps 10] [--repeats 5] [--threads 1]

Drapes a template pattern with the shipped weights (random weights of the same
layout when there are none: the mesh is then as large, the numbers as
meaningful for the cost) without the relax, then relaxes the welded mesh two
ways from the same start:

- ``EdgeRelax`` (what the pipeline runs): each global step a few warm-started
  conjugate-gradient iterations, on SciPy sparse products in a ``(3, V)`` layout;
- the torch reference: the same solve as the pipeline ran it before, in torch
  (CSR products on ``(V, 3)`` tensors, index gathers and scatters);
- the reference: the same local-global steps (``EdgeRelax``'s own) with every
  global step solved exactly by a SciPy sparse LU factorisation (made once,
  like the pipeline's kept relax), at the same anchor.

It prints the build and relax times of each, their ratios, how far the results
lie apart and the edges' median ``|length / rest - 1|`` before and after.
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
from diffgi.relax import EdgeRelax, rest_edges, stretch


class ExactRelax(EdgeRelax):
    """The reference: :class:`EdgeRelax`'s own local-global steps, each global step an exact sparse LU solve."""

    def __init__(self, mesh, anchor: float) -> None:
        super().__init__(mesh, anchor)
        self._lu = splu(self.system.tocsc(), permc_spec="MMD_AT_PLUS_A")

    def _solve(self, b, x):
        b_v3 = b.reshape(3, self.vertices).T.astype(np.float64)
        return np.ascontiguousarray(self._lu.solve(b_v3).T, dtype=np.float32).ravel()


class TorchRelax:
    """The torch reference: the pipeline's relax as it ran before (the same local-global steps and CG solve, on
    ``(V, 3)`` float32 tensors with a CSR system, index gathers and ``index_add_`` scatters)."""

    def __init__(self, mesh, anchor: float, inner: int = 10) -> None:
        import warnings

        self.edges_e2, self.rest_e = rest_edges(mesh)
        self.vertices, self.inner = len(mesh.verts_v3), inner
        n_v, e = self.vertices, self.edges_e2
        self.weight = anchor * 2.0 * len(e) / max(n_v, 1)
        self._i, self._j = torch.from_numpy(e[:, 0]), torch.from_numpy(e[:, 1])
        diag = np.bincount(e.ravel(), minlength=n_v) + self.weight
        system = EdgeRelax(mesh, anchor).system
        with warnings.catch_warnings():  # torch calls its CSR support beta
            warnings.simplefilter("ignore", UserWarning)
            self._system = torch.sparse_csr_tensor(torch.from_numpy(system.indptr.astype(np.int64)),
                                                   torch.from_numpy(system.indices.astype(np.int64)),
                                                   torch.from_numpy(system.data.astype(np.float32)), (n_v, n_v))
        self._dinv = torch.from_numpy((1.0 / diag).astype(np.float32))[:, None]
        self._rest = torch.from_numpy(self.rest_e).to(torch.float32)

    def __call__(self, verts_v3: np.ndarray, iterations: int) -> np.ndarray:
        origin = verts_v3.mean(axis=0)
        start = torch.from_numpy((verts_v3 - origin).astype(np.float32))
        pull, x = self.weight * start, start.clone()
        with torch.no_grad():
            for _ in range(iterations):
                d = x[self._i] - x[self._j]
                d = d * (self._rest / d.norm(dim=1).clamp_min(1e-12))[:, None]
                b = torch.zeros_like(x).index_add_(0, self._i, d).index_add_(0, self._j, -d) + pull
                r = b - self._system @ x
                z = r * self._dinv
                p, rz = z, (r * z).sum(0)
                for _ in range(self.inner):
                    q = self._system @ p
                    alpha = rz / (p * q).sum(0).clamp_min(1e-30)
                    x = x + alpha * p
                    r = r - alpha * q
                    z = r * self._dinv
                    rz_next = (r * z).sum(0)
                    p = z + (rz_next / rz.clamp_min(1e-30)) * p
                    rz = rz_next
        return x.double().numpy() + origin


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t0) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="tee", choices=templates.FAMILIES)
    parser.add_argument("--steps", type=int, help="relax steps (default: the shipped pipeline's, else 10)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the drape process runs its finish "
                                                                "on one)")
    args = parser.parse_args()
    torch.set_num_threads(max(1, args.threads))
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
    EdgeRelax(mesh, anchor), TorchRelax(mesh, anchor)  # imports and first-call costs out of the timings
    fast, fast_build = _timed(lambda: EdgeRelax(mesh, anchor))
    old, old_build = _timed(lambda: TorchRelax(mesh, anchor))
    exact, exact_build = _timed(lambda: ExactRelax(mesh, anchor))
    runs_fast, runs_old = [], []
    for _ in range(args.repeats):  # interleaved, so that a swing of the machine's speed hits both
        runs_fast.append(_timed(lambda: fast(x0, steps)))
        runs_old.append(_timed(lambda: old(x0, steps)))
    runs_exact = [_timed(lambda: exact(x0, steps)) for _ in range(max(1, args.repeats // 2))]
    t_fast, t_old, t_exact = (np.median([t for _, t in runs]) for runs in (runs_fast, runs_old, runs_exact))
    x_fast, x_old, x_exact = runs_fast[0][0], runs_old[0][0], runs_exact[0][0]

    def off(x: np.ndarray) -> float:
        return float(np.median(np.abs(stretch(x, fast.edges_e2, fast.rest_e) - 1)))

    print(f"isometric relax of a {args.family} drape ({what}; {len(x0)} vertices, {len(fast.edges_e2)} edges), "
          f"{steps} steps, anchor {anchor:g}; torch threads {torch.get_num_threads()}")
    print(f"  EdgeRelax (CG, {fast.inner} iterations a step): build {fast_build:7.1f} ms, relax {t_fast:7.1f} ms")
    print(f"  the same in torch (before):         build {old_build:7.1f} ms, relax {t_old:7.1f} ms")
    print(f"  relax: {t_fast:.1f} ms against {t_old:.1f} ms in torch = {t_fast / t_old:.2f}x; the two apart by "
          f"{np.abs(x_fast - x_old).max() * 1e6:.1f} um at most")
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

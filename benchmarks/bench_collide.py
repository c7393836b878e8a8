"""The push-out of a learned drape from the mannequin: the collider's KD-tree against SciPy's, same run.

    python benchmarks/bench_collide.py [--repeats 5]

Drapes each shipped example pattern with the shipped weights (no push-out),
then times :meth:`diffgi.garment.collision.BodyCollider.push_out` (pykdtree)
and the same passes over a SciPy ``cKDTree`` of the same body samples, the
reference. Prints the median times, their ratio and whether both moved
every vertex to exactly the same place.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import median_ms  # noqa: E402


def scipy_collider(collider):
    """The reference: a copy of ``collider`` whose push-out passes query a SciPy tree of the same samples."""
    from scipy.spatial import cKDTree

    tree = cKDTree(collider.points_s3)
    ref = copy.copy(collider)
    ref._nearest = lambda points_p3: tree.query(points_p3)[1]
    return ref


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    from diffgi.garment.io.native import load_pattern
    from diffgi.paths import example_pattern
    from diffgi.pipeline import DrapePipeline

    torch.set_num_threads(1)
    pipe = DrapePipeline.from_pretrained()
    collider = pipe.collider
    reference = scipy_collider(collider)
    for name in ("tee", "shirt", "dress", "skirt", "trousers"):
        verts = pipe(load_pattern(example_pattern(name)), seed=0, collide=False).mesh.verts_v3
        ours = median_ms(lambda v=verts: collider.push_out(v, pipe.clearance), args.repeats)
        ref = median_ms(lambda v=verts: reference.push_out(v, pipe.clearance), args.repeats)
        same = np.array_equal(collider.push_out(verts, pipe.clearance)[0], reference.push_out(verts, pipe.clearance)[0])
        print(f"{name:9s} {len(verts):6d} vertices: push-out {ours:6.1f} ms, SciPy tree {ref:6.1f} ms "
              f"({ours / ref:.2f}x); same result: {same}")


if __name__ == "__main__":
    main()

"""The push-out of a learned drape from the mannequin: the collider's KD-tree against SciPy's, same run.

    python benchmarks/bench_collide.py [--repeats 5]

Drapes each shipped example pattern with the shipped weights (no push-out),
then times :meth:`diffgi.garment.collision.BodyCollider.push_out` (pykdtree)
and the same three passes over a SciPy ``cKDTree`` of the same body samples,
the reference. Prints the median times, their ratio and whether both moved
every vertex to exactly the same place.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import median_ms  # noqa: E402


def scipy_push_out(collider, points_p3: np.ndarray, clearance: float, passes: int = 3) -> np.ndarray:
    """The reference: :meth:`BodyCollider.push_out`'s passes over a SciPy tree of the collider's samples."""
    from scipy.spatial import cKDTree

    tree = cKDTree(collider.points_s3)
    points_p3 = np.array(points_p3, dtype=np.float64)
    look = np.arange(len(points_p3))
    for _ in range(passes):
        _, nearest = tree.query(points_p3[look])
        normal_k3 = collider.normals_s3[nearest]
        depth_k = np.einsum("ki,ki->k", points_p3[look] - collider.points_s3[nearest], normal_k3)
        hit = depth_k < clearance
        look, normal_k3, depth_k = look[hit], normal_k3[hit], depth_k[hit]
        points_p3[look] += (clearance - depth_k)[:, None] * normal_k3
        if len(look) == 0:
            break
    return points_p3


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
    for name in ("tee", "shirt", "dress", "skirt", "trousers"):
        verts = pipe(load_pattern(example_pattern(name)), seed=0, collide=False).mesh.verts_v3
        ours = median_ms(lambda v=verts: collider.push_out(v, pipe.clearance), args.repeats)
        ref = median_ms(lambda v=verts: scipy_push_out(collider, v, pipe.clearance), args.repeats)
        same = np.array_equal(collider.push_out(verts, pipe.clearance)[0],
                              scipy_push_out(collider, verts, pipe.clearance))
        print(f"{name:9s} {len(verts):6d} vertices: push-out {ours:6.1f} ms, SciPy tree {ref:6.1f} ms "
              f"({ours / ref:.2f}x); same result: {same}")


if __name__ == "__main__":
    main()

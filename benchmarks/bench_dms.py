"""Differentiable marching squares on a full 256^2 garment geometry image, on this machine's CPU.

    python benchmarks/bench_dms.py [--repeats 50] [--threads N]

Times, in the same run and on the same geometry image (the example skirt):
``skimage.measure.find_contours`` (contours only, the reference), the DMS
forward pass, DMS forward + backward (a loss on vertices and UVs), and the
occupancy tessellation forward. Prints medians and ratios. Targets: DMS
forward + backward <= 5 ms, forward within 3x of find_contours.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from _timing import median_ms
from skimage.measure import find_contours

from diffgi.convert import mesh_to_gi
from diffgi.dms import extract
from diffgi.obj_io import load_mesh
from diffgi.tessellate import tessellate

EXAMPLE = Path(__file__).resolve().parents[1] / "resources" / "examples" / "skirt.obj"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    gi = mesh_to_gi(load_mesh(EXAMPLE), resolution=256)
    tsdf = torch.from_numpy(gi.tsdf)
    pos = torch.from_numpy(gi.position)
    mesh = extract(tsdf, pos)

    def fwd_bwd():
        t = tsdf.clone().requires_grad_()
        p = pos.clone().requires_grad_()
        m = extract(t, p)
        (m.verts_v3.square().sum() + m.xy_v2.square().sum()).backward()

    ref = median_ms(lambda: find_contours(gi.tsdf, 0, fully_connected="low"), args.repeats, warmup=3)
    fwd = median_ms(lambda: extract(tsdf, pos), args.repeats, warmup=3)
    both = median_ms(fwd_bwd, args.repeats, warmup=3)
    tess = median_ms(lambda: tessellate(tsdf > 0, pos), args.repeats, warmup=3)
    print(f"256^2 GI of {EXAMPLE.name}: DMS mesh {len(mesh.verts_v3)} vertices, {len(mesh.faces_f3)} faces; "
          f"torch threads {torch.get_num_threads()}; median of {args.repeats}")
    print(f"find_contours (reference, contours only): {ref:6.2f} ms")
    print(f"DMS forward:                              {fwd:6.2f} ms = {fwd / ref:4.2f}x find_contours "
          f"({'meets' if fwd <= 3 * ref else 'misses'} the 3x target)")
    print(f"DMS forward + backward:                   {both:6.2f} ms = {both / ref:4.2f}x find_contours "
          f"({'meets' if both <= 5 else 'misses'} the 5 ms target)")
    print(f"occupancy tessellation forward:           {tess:6.2f} ms = {tess / ref:4.2f}x find_contours")


if __name__ == "__main__":
    main()

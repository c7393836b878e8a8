"""Seconds per physics drape on this machine, cold (compiling kernels) and warm (kernel cache).

    python benchmarks/bench_drape.py [--garments tee dress skirt]

Runs each measurement in a fresh process: *cold* with an empty warp kernel
cache (first use on a new machine), *warm* with the shared cache
(``$DIFFGI_WARP_CACHE``). Default cloth density. Prints seconds per garment,
the simulation's own time, the drape quality (mean seam gap, vertices the
solver left inside the body) and garments per hour for the dataset
generator. Reference: the simulation time of the warm skirt, printed first.
Target: <= 20 s warm per garment.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
from diffgi.garment import templates as T
from diffgi.garment.body import mannequin
from diffgi.garment.drape import drape
body = mannequin()
out = []
for fam in sys.argv[1:]:
    t = time.perf_counter()
    r = drape(T.make(fam), body)
    out.append({"family": fam, "wall_s": time.perf_counter() - t, "sim_s": r.stats["total_s"],
                "particles": r.stats["particles"], "frames": r.stats["frames"],
                "gap_mm": float(r.seam_gap.mean() * 1000), "pushed": r.stats["pushed_out"]})
print(json.dumps({"process_s": time.perf_counter() - t0, "drapes": out}))
"""


def _run(garments: list[str], cache: str) -> dict:
    env = dict(os.environ, DIFFGI_WARP_CACHE=cache)
    proc = subprocess.run([sys.executable, "-c", CHILD, *garments], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise SystemExit(f"bench_drape: the drape process failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--garments", nargs="+", default=["skirt", "tee", "dress"])
    args = parser.parse_args()
    shared = os.environ.get("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
    _run(args.garments[:1], shared)  # make sure the shared cache is filled
    with tempfile.TemporaryDirectory() as empty:
        t = time.perf_counter()
        _run(args.garments[:1], empty)
        cold_s = time.perf_counter() - t
    t = time.perf_counter()
    warm = _run(args.garments, shared)
    warm_total = time.perf_counter() - t
    ref = warm["drapes"][0]["sim_s"]
    print(f"reference: warm {args.garments[0]} simulation {ref:.1f} s")
    print(f"cold: {cold_s:.1f} s for the first {args.garments[0]} in a new process with an empty kernel cache "
          f"({cold_s / ref:.2f}x the reference)")
    print(f"warm process: {warm_total:.1f} s for {len(args.garments)} garments "
          f"(start-up and kernel loading {warm['process_s'] - sum(d['wall_s'] for d in warm['drapes']):.1f} s)")
    for d in warm["drapes"]:
        verdict = "meets" if d["wall_s"] <= 20 else "misses"
        print(f"  {d['family']:8s} {d['wall_s']:5.1f} s ({d['sim_s'] / ref:.2f}x), {d['particles']} particles, "
              f"{d['frames']} frames, mean seam gap {d['gap_mm']:.1f} mm, {d['pushed']} vertices pushed out of "
              f"the body; {verdict} the 20 s target")
    per = sum(d["wall_s"] for d in warm["drapes"]) / len(warm["drapes"])
    print(f"generator: {3600 / per:.0f} garments per hour per drape process at {per:.1f} s each")


if __name__ == "__main__":
    main()

"""The realistic mannequin against the measurements it is asked for: 20 sampled bodies, each deformed and measured
again on the deformed mesh (girths as a tape measures them), error per measurement in cm; and what a body costs.

    python benchmarks/bench_body.py [--n 20] [--seed 0]

Bodies are sampled as the data generator samples them (``templates.sample``: every measurement +-8% about
``Body()``, arm angle 35-55 degrees). Reference for the timing: measuring the undeformed average body once
(landmarks only), in the same run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

KEYS = ("height", "bust", "waist", "hip", "shoulder_width", "arm_length", "inseam", "arm_angle")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    from diffgi.garment import templates
    from diffgi.garment.body import average_body, deformed_body

    t = time.perf_counter()
    average_body().landmarks()
    ref = time.perf_counter() - t
    errors, seconds = [], []
    for k in range(args.n):
        body = templates.sample(seed=args.seed + k)[1]
        t = time.perf_counter()
        b = deformed_body(body)
        seconds.append(time.perf_counter() - t)
        got = b.landmarks().measurements()
        errors.append([got[key] - getattr(body, key) for key in KEYS])
    e = np.abs(np.array(errors))
    print(f"{args.n} sampled bodies (seeds {args.seed}-{args.seed + args.n - 1}), deformed and measured again\n")
    print("| measurement | mean abs error | max abs error |")
    print("|---|---|---|")
    for j, key in enumerate(KEYS):
        unit = "deg" if key == "arm_angle" else "cm"
        print(f"| {key} | {e[:, j].mean():.2f} {unit} | {e[:, j].max():.2f} {unit} |")
    s = np.array(seconds)
    print(f"\ndeforming a body: {s.mean():.2f} s mean, {s.max():.2f} s max ({s.mean() / ref:.1f}x measuring the "
          f"average body once: {ref:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

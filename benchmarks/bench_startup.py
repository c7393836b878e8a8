"""A cold start: what a fresh process pays before its first drape (the app's drape process, a CLI call, the
self-test), stage by stage, each in a process of its own.

    python benchmarks/bench_startup.py [--runs 3] [--weights DIR]

Stages, each the median of ``--runs`` fresh processes (seconds, the process's own clock from its first line):

- ``import torch``: the floor every stage stands on (the reference);
- ``import diffusers' AutoencoderKL``: what loading the VAE cost when the project imported it from diffusers;
- ``load the drape pipeline``: ``import diffgi.pipeline`` and ``DrapePipeline.from_pretrained`` (the shipped
  weights unless ``--weights``);
- ``build the mannequin``: the default body, deformed and measured (:func:`diffgi.garment.body.mannequin`);
- ``first drape``: load, then drape the shipped tee (body, collider and the finish's plans made on the way).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_CLOCK = "import time\nt0 = time.perf_counter()\n"
_DONE = "import json\nprint(json.dumps(time.perf_counter() - t0))\n"
STAGES = {
    "import torch": "import torch\n",
    "import diffusers' AutoencoderKL": "import torch\nfrom diffusers import AutoencoderKL\n",
    "load the drape pipeline": "from diffgi.pipeline import DrapePipeline\npipe = DrapePipeline.from_pretrained({w})\n",
    "build the mannequin": "from diffgi.garment.body import mannequin\nmannequin()\n",
    "first drape": ("from diffgi.pipeline import DrapePipeline\nfrom diffgi.garment.io.native import load_pattern\n"
                    "from diffgi.paths import example_pattern\npipe = DrapePipeline.from_pretrained({w})\n"
                    "pipe(load_pattern(example_pattern('tee')))\n"),
}


def _seconds(code: str) -> float:
    r = subprocess.run([sys.executable, "-c", _CLOCK + code + _DONE], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    if r.returncode != 0:
        raise SystemExit(f"bench_startup: a stage failed: {r.stderr.strip().splitlines()[-1]}")
    return float(json.loads(r.stdout.strip().splitlines()[-1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--weights", type=Path, default=None, help="a drape pipeline folder (default: the shipped one)")
    args = ap.parse_args(argv)
    weights = "None" if args.weights is None else repr(str(args.weights.resolve()))
    print(f"cold start, the median of {args.runs} fresh processes per stage\n")
    print("| stage | seconds | x import torch |")
    print("|---|---|---|")
    ref = None
    for name, code in STAGES.items():
        s = statistics.median(_seconds(code.format(w=weights)) for _ in range(args.runs))
        ref = ref or s
        print(f"| {name} | {s:.2f} | {s / ref:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

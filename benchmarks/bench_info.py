"""``diffgi info`` on a large graded DXF file, wall time including the interpreter's start-up, against the
start-up alone (``python -c "import diffgi.cli"``) measured in the same run.

    python benchmarks/bench_info.py [--pieces 17] [--sizes 15] [--points 400] [--repeats 5]

The file is made with ezdxf the way graded CAD exports are: every size of every piece its own block (17 x 15 =
255 blocks), outlines of ``--points`` points with turn and curve points, notches, grain lines and annotation
text. Target: under 1.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def graded_file(path: Path, pieces: int, sizes: int, points: int) -> None:
    import ezdxf

    doc = ezdxf.new("R2000", units=4)
    for layer in ("1", "2", "3", "4", "7"):
        doc.layers.add(layer)
    msp = doc.modelspace()
    msp.add_text("Style Name: BENCH", dxfattribs={"layer": "1"})
    msp.add_text(f"Sample Size: {36 + 2 * (sizes // 2)}", dxfattribs={"layer": "1", "insert": (0, -3)})
    msp.add_text("Units: METRIC", dxfattribs={"layer": "1", "insert": (0, -6)})
    rng = np.random.default_rng(0)
    for k in range(pieces):
        w, h = rng.uniform(150, 700, size=2)  # mm
        t = np.linspace(0, 2 * np.pi, points, endpoint=False)
        base = np.stack([w / 2 * np.cos(t) * (1 + 0.08 * np.cos(3 * t)), h / 2 * np.sin(t)], axis=1)
        corners = np.linspace(0, points, 6, endpoint=False).astype(int)
        for s in range(sizes):
            size = str(36 + 2 * s)
            g = 1 + 0.025 * (s - sizes // 2)
            pts = base * g
            b = doc.blocks.new(name=f"P{k}_{size}")
            b.add_lwpolyline([tuple(q) for q in pts], format="xy", close=True, dxfattribs={"layer": "1"})
            for i in corners:
                b.add_point(tuple(pts[i]), dxfattribs={"layer": "2"})
            for i in range(points):
                if i not in corners:
                    b.add_point(tuple(pts[i]), dxfattribs={"layer": "3"})
            b.add_point(tuple(pts[points // 4]), dxfattribs={"layer": "4"})
            b.add_line((0, -h / 4 * g), (0, h / 4 * g), dxfattribs={"layer": "7"})
            for j, text in enumerate((f"Piece Name: PIECE{k}", f"Size: {size}", "Quantity: 1", "Category: SHELL")):
                b.add_text(text, dxfattribs={"layer": "1", "insert": (0, -10 * j)})
            msp.add_blockref(b.name, (k * 800, s * 800))
    doc.saveas(path)


def _wall(cmd: list[str], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        out.append(time.perf_counter() - t)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pieces", type=int, default=17)
    ap.add_argument("--sizes", type=int, default=15)
    ap.add_argument("--points", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "graded.dxf"
        graded_file(path, args.pieces, args.sizes, args.points)
        mb = path.stat().st_size / 1e6
        info = _wall([sys.executable, "-m", "diffgi.cli", "info", str(path)], args.repeats)
        start = _wall([sys.executable, "-c", "import diffgi.cli"], args.repeats)
    mi, ms = statistics.median(info), statistics.median(start)
    print(f"graded file: {args.pieces} pieces x {args.sizes} sizes = {args.pieces * args.sizes} blocks, "
          f"{args.points} points an outline, {mb:.1f} MB")
    print(f"diffgi info (wall, start-up included): median {mi:.2f} s, best {min(info):.2f} s  (target < 1.5 s)")
    print(f"reference, start-up alone (import diffgi.cli): median {ms:.2f} s")
    print(f"ratio info / start-up: {mi / ms:.1f}x")


if __name__ == "__main__":
    main()

"""``kill -9`` during every writer: each writer saves the same file over and over in a process of its own that is
killed at a random moment; after each kill the file must be absent, the old or the new one (read back whole by its
reader), and after the next save no temporary may be left beside it.

    python benchmarks/kill_writers.py [--kills 100] [--writers pattern,project,dxf,svg,exr,obj,pipeline]

Prints per writer: kills, partial files (a file its reader refuses), temporaries left after the next save, and the
temporaries seen right after the kills (which the next save removes).
"""

from __future__ import annotations

import argparse
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WRITERS = ("pattern", "project", "dxf", "svg", "exr", "obj", "pipeline")
TARGET = {"pattern": "p.json", "project": "p.dgs", "dxf": "p.dxf", "svg": "p.svg", "exr": "g.exr", "obj": "m.obj",
          "pipeline": "pipe"}


def write(writer: str, target: Path, k: int) -> None:
    """One save of ``writer`` to ``target`` (content varies with ``k``)."""
    from diffgi.garment import templates
    from diffgi.garment.templates import Design

    pattern = templates.make(("tee", "shirt", "dress")[k % 3], design=Design())
    if writer == "pattern":
        from diffgi.garment.io.native import save_pattern

        save_pattern(target, pattern)
    elif writer == "project":
        from app.model.project import Project, save_project

        save_project(target, Project(pattern))
    elif writer == "dxf":
        from diffgi.garment.io.dxf import save_dxf

        save_dxf(target, pattern)
    elif writer == "svg":
        from diffgi.garment.io.svg import save_svg

        save_svg(target, pattern)
    elif writer == "exr":
        from diffgi import load_mesh, mesh_to_gi

        mesh_to_gi(load_mesh(REPO / "resources" / "examples" / "skirt.obj"), resolution=(128, 256)[k % 2]).save(target)
    elif writer == "obj":
        from diffgi.garment.layout import flat_mesh
        from diffgi.obj_io import write_obj

        write_obj(target, flat_mesh(pattern, max_area=(2.0, 0.5)[k % 2]))
    elif writer == "pipeline":
        sys.path.insert(0, str(REPO / "tests"))
        from helpers import tiny_drape_pipeline

        tiny_drape_pipeline(steps=1 + k % 2).save_pretrained(target)


def check(writer: str, target: Path) -> bool:
    """Whether ``target`` is absent or whole (its reader takes it)."""
    if not target.exists():
        return True
    try:
        if writer == "pattern":
            from diffgi.garment.io.native import load_pattern

            load_pattern(target)
        elif writer == "project":
            from app.model.project import load_project

            load_project(target)
        elif writer == "dxf":
            from diffgi.garment.io.dxf import load_dxf

            load_dxf(target)
        elif writer == "svg":
            text = target.read_text()
            if not text.rstrip().endswith("</svg>"):
                return False
        elif writer == "exr":
            from diffgi.geometry_image import GeometryImage

            GeometryImage.load(target)
        elif writer == "obj":
            from diffgi.obj_io import read_obj

            if len(read_obj(target).faces_f3) == 0:
                return False
        elif writer == "pipeline":
            from diffgi.pipeline import DrapePipeline

            DrapePipeline.from_pretrained(target)
    except (ValueError, OSError):
        return False
    return True


def temporaries(folder: Path) -> list[Path]:
    from diffgi.atomic import is_temporary

    return [p for p in folder.iterdir() if is_temporary(p.name) or ".partial-" in p.name or ".old-" in p.name]


def loop(writer: str, target: str) -> None:
    """The killed process: say ready, then save forever."""
    write(writer, Path(target), 0)  # imports and caches warm
    print("ready", flush=True)
    k = 1
    while True:
        write(writer, Path(target), k)
        k += 1


def run(writer: str, kills: int, rng: random.Random) -> dict:
    partial = left = seen = 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        target = folder / TARGET[writer]
        for k in range(kills):
            proc = subprocess.Popen([sys.executable, __file__, "--loop", writer, str(target)], stdout=subprocess.PIPE,
                                    stderr=subprocess.DEVNULL, text=True)
            proc.stdout.readline()
            time.sleep(rng.uniform(0.0, 0.4))
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            seen += len(temporaries(folder))
            partial += not check(writer, target)
            write(writer, target, k)
            left += len(temporaries(folder))
            print(f"  {writer}: {k + 1}/{kills}", file=sys.stderr, end="\r")
    return {"kills": kills, "partial": partial, "left": left, "seen": seen}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--loop"]:
        loop(argv[1], argv[2])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=100)
    ap.add_argument("--writers", default=",".join(WRITERS))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    rows = [(w, run(w, args.kills, rng)) for w in args.writers.split(",") if w]
    print("\n| writer | kills | partial files | temporaries left after the next save | temporaries seen after a kill |")
    print("|---|---|---|---|---|")
    for w, r in rows:
        print(f"| {w} | {r['kills']} | {r['partial']} | {r['left']} | {r['seen']} |")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    raise SystemExit(main())

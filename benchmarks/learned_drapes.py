"""The learned drape of patterns outside the data set, beside their Newton drape: GarmentCode's shirt and dress
fixtures and garments drawn without placements (a tube skirt, a poncho, a hooded top), auto-arranged.

    python benchmarks/learned_drapes.py [--pipeline resources/weights/drape] [--pictures docs/learned]
        [--only gc_shirt,poncho] [--out out/arrange_drapes]

Per pattern (:func:`arrange_drapes.patterns`): its placements removed and made again by ``auto_arrange``; the
Newton drape of that arrangement (kept under ``--out`` as ``NAME-auto.npz``, shared with
``benchmarks/arrange_drapes.py``, so a second run drapes nothing); the pipeline's learned drape on the same body;
the plausibility report of both (:mod:`diffgi.garment.quality`) and the learned drape's vertex error against the
Newton one at the same pattern point (:func:`training.drape_eval.vertex_error`). Pictures (``--pictures``): the
learned drape above the Newton drape, front and side, one PNG per pattern; ``--sheet PNG`` puts the front views
of all of them side by side in one picture.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "benchmarks")]

DEFAULT = ("gc_shirt", "gc_dress", "tube_skirt", "poncho", "hoodie")


def _poly(mesh):
    import pyvista as pv

    return pv.PolyData(np.asarray(mesh.verts_v3), np.c_[np.full(len(mesh.faces_f3), 3), mesh.faces_f3].ravel())


def picture(path: Path, name: str, learned, physics, body_mesh) -> None:
    """``path``: the learned drape (top row) and the Newton drape (bottom row), front and side views."""
    import pyvista as pv
    from arrange_drapes import add_view

    body = _poly(body_mesh)
    p = pv.Plotter(shape=(2, 2), window_size=(560, 720), off_screen=True)
    for i, (kind, mesh) in enumerate((("learned", learned), ("Newton", physics))):
        m = _poly(mesh)
        m["panel"] = np.asarray(mesh.face_groups_f, dtype=float)
        for j, (az, view) in enumerate(((0, "front"), (90, "side"))):
            p.subplot(i, j)
            add_view(p, body, m, f"{name}: {kind}, {view}", az, 1.3)
    tmp = path.with_suffix(".tmp.png")
    p.screenshot(str(tmp))
    p.close()
    os.replace(tmp, path)


def sheet(path: Path, pictures: list[Path]) -> None:
    """``path``: the front views (left half) of the per-pattern ``pictures``, side by side."""
    from PIL import Image

    fronts = []
    for pic in pictures:
        im = Image.open(pic).convert("RGB")
        fronts.append(im.crop((0, 0, im.width // 2, im.height)))
    out = Image.new("RGB", (sum(f.width for f in fronts), max(f.height for f in fronts)), "white")
    x = 0
    for f in fronts:
        out.paste(f, (x, 0))
        x += f.width
    tmp = path.with_suffix(".tmp.png")
    out.save(tmp)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pipeline", type=Path, default=REPO / "resources" / "weights" / "drape")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "arrange_drapes", help="where Newton drapes are kept")
    ap.add_argument("--pictures", type=Path, default=None, help="folder for the pictures (default: none)")
    ap.add_argument("--sheet", type=Path, default=None, help="one picture of every pattern's front views "
                    "(needs --pictures)")
    ap.add_argument("--only", default=",".join(DEFAULT), help="comma-separated pattern names")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    os.environ.setdefault("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
    import arrange_drapes as A

    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.body import mannequin
    from diffgi.garment.quality import plausibility
    from diffgi.pipeline import DrapePipeline
    from training.drape_eval import vertex_error

    args.out.mkdir(parents=True, exist_ok=True)
    if args.pictures:
        args.pictures.mkdir(parents=True, exist_ok=True)
    pipe = DrapePipeline.from_pretrained(args.pipeline)
    only = [x for x in args.only.split(",") if x]
    known = A.patterns()
    missing = [n for n in only if n not in known]
    if missing:
        print(f"learned_drapes: unknown or unavailable patterns {missing}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    rows = []
    for name in only:
        pattern, body, _ = known[name]
        arranged = auto_arrange(pattern, body, reset=True).pattern
        physics = A._mesh(A._drape(args.out / f"{name}-auto.npz", arranged, body))
        body_mesh = mannequin(body)
        pipe.body = body_mesh
        pipe(arranged, seed=args.seed)  # warm: the mesh plan of a new pattern is timed apart
        t = time.perf_counter()
        result = pipe(arranged, seed=args.seed)
        ms = (time.perf_counter() - t) * 1e3
        learned = result.mesh
        q_l = plausibility(learned, collider=pipe.collider)
        q_p = plausibility(physics, collider=pipe.collider)
        err = vertex_error(learned, physics)
        err = err[np.isfinite(err)]
        rows.append((name, len(pattern.panels), q_l, q_p, float(err.mean()) * 100, float(np.percentile(err, 95)) * 100,
                     ms))
        if args.pictures:
            picture(args.pictures / f"{name}.png", name, learned, physics, body_mesh)
        print(f"  {name}: learned {'plausible' if q_l.plausible else 'IMPLAUSIBLE'}", file=sys.stderr)
    print(f"learned drapes of {args.pipeline} against Newton, both from the auto-arrangement")
    print("| pattern | panels | learned: plausible | area 3D/flat | stretch p95 | sharp folds | inside body | "
          "Newton: plausible | vertex error mean / p95 (cm) | learned drape (ms) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, panels, q, qp, mean, p95, ms in rows:
        a = q.area_ratio.values()
        print(f"| {name} | {panels} | {'yes' if q.plausible else 'no: ' + '; '.join(q.problems)} | "
              f"{min(a):.2f}-{max(a):.2f} | {q.stretch['p95']:.3f} | {100 * q.sharp_folds:.1f}% | "
              f"{100 * q.inside_body:.2f}% | {'yes' if qp.plausible else 'no: ' + '; '.join(qp.problems)} | "
              f"{mean:.2f} / {p95:.2f} | {ms:.0f} |")
    if args.pictures and args.sheet:
        sheet(args.sheet, [args.pictures / f"{name}.png" for name in only])
    kept = sum(q.plausible for _, _, q, _, _, _, _ in rows)
    print(f"plausible learned drapes: {kept} of {len(rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

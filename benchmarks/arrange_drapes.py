"""Auto-arrangement, measured by the physics: patterns arranged from scratch and draped by Newton on the realistic
mannequin, against the drape from their own placements and against Newton's own spread.

    python benchmarks/arrange_drapes.py [--out out/arrange_drapes] [--pictures docs/arrange] [--only tee,poncho]

Patterns: the five templates (on ``Body()``), GarmentCode's shirt and dress fixtures (on the average body their
placements were made for), and garments drawn without placements (``tests/garment_builders.py``: a two-rectangle
tube skirt, a poncho, a hoodie, a 12-panel jumpsuit). Per pattern:

- ``auto``: its placements removed (``auto_arrange(reset=True)``) and draped; its plausibility report
  (:mod:`diffgi.garment.quality`; limits: area 0.9-1.1x flat, stretch p95 <= 1.15, sharp folds <= 3%, layered
  <= 10%, inside the body <= 1%);
- ``own`` (patterns that have placements): draped from them; ``jitter``: the same start moved by 1 mm noise, to
  give Newton's own spread; the table gives the mean vertex distance of auto and of jitter to own (the cloth meshes
  are the same, vertex for vertex).

Each drape is kept under ``--out`` (``NAME-KIND.npz``), so a second run only draws the table and the pictures.
Pictures (front, side, back of each auto drape) go to ``--pictures``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]  # REPO first: tests/diffgi/ (no __init__) must not shadow diffgi


def patterns() -> dict[str, tuple[object, object, bool]]:
    """``name -> (pattern, body, has its own placements)``."""
    import garment_builders as G

    from diffgi.garment import templates as T
    from diffgi.garment.body import average_measurements

    out: dict[str, tuple[object, object, bool]] = {f: (T.make(f), T.Body(), True) for f in T.FAMILIES}
    fixtures = REPO.parent / "shared" / "fixtures" / "garmentcode"
    if fixtures.is_dir():
        from diffgi.garment.io import read_any

        avg = average_measurements()
        out["gc_shirt"] = (read_any(fixtures / "shirt_mean_specification.json").pattern, avg, True)
        out["gc_dress"] = (read_any(fixtures / "dress_pencil_specification.json").pattern, avg, True)
    for name in ("tube_skirt", "poncho", "hoodie", "jumpsuit"):
        out[name] = (getattr(G, name)(), T.Body(), False)
    return out


def _drape(path: Path, pattern, body, jitter: float = 0.0) -> dict:
    """The drape (kept in ``path``): verts, faces, uv, panel, seam pairs, stats."""
    if path.is_file():
        d = np.load(path, allow_pickle=False)
        return {k: d[k] for k in d.files}
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import cloth_mesh, drape

    start = None
    if jitter:
        cm = cloth_mesh(pattern)
        start = cm.xyz_v3 + np.random.default_rng(1).normal(0.0, jitter, cm.xyz_v3.shape)
    t = time.perf_counter()
    r = drape(pattern, mannequin(body), start_v3=start)
    out = {"v": r.verts_v3, "f": r.faces_f3, "uv": r.uv_v2, "p": r.panel_v, "s": r.seam_pairs,
           "seconds": np.float64(time.perf_counter() - t), "frames": np.int64(r.stats["frames"]),
           "settled": np.bool_(r.stats["settled"]), "names": np.array(r.panel_names)}
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **out)
    os.replace(tmp, path)
    return out


def _mesh(d: dict):
    from diffgi.mesh import UVMesh

    return UVMesh(d["v"], d["f"], d["uv"], d["f"], d["p"][d["f"][:, 0]], [str(n) for n in d["names"]])


def add_view(p, body_poly, garment_poly, text: str, azimuth: float, zoom: float) -> None:
    """Draw the mannequin and the garment (coloured by its ``panel`` cell array) in the plotter's current subplot,
    seen from ``azimuth`` degrees round the front."""
    p.add_mesh(body_poly, color="tan", smooth_shading=True)
    p.add_mesh(garment_poly, scalars="panel", cmap="tab10", show_scalar_bar=False, smooth_shading=True)
    p.add_text(text, font_size=7)
    p.camera_position = "xy"
    p.camera.azimuth = azimuth
    p.camera.zoom(zoom)


def _picture(path: Path, d: dict, body) -> None:
    import pyvista as pv

    from diffgi.garment.body import mannequin

    b = mannequin(body)
    bm = pv.PolyData(b.verts_v3, np.c_[np.full(len(b.faces_f3), 3), b.faces_f3].ravel())
    gm = pv.PolyData(d["v"], np.c_[np.full(len(d["f"]), 3), d["f"]].ravel())
    gm["panel"] = d["p"].astype(float)
    p = pv.Plotter(shape=(1, 3), window_size=(720, 400), off_screen=True)
    for j, (az, name) in enumerate(((0, "front"), (90, "side"), (180, "back"))):
        p.subplot(0, j)
        add_view(p, bm, gm, f"{path.stem} {name}", az, 1.35)
    p.screenshot(str(path))
    p.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "out" / "arrange_drapes")
    ap.add_argument("--pictures", type=Path, default=None, help="folder for the pictures (default: none)")
    ap.add_argument("--only", default="", help="comma-separated pattern names")
    args = ap.parse_args(argv)
    os.environ.setdefault("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.body import mannequin
    from diffgi.garment.quality import plausibility

    args.out.mkdir(parents=True, exist_ok=True)
    if args.pictures:
        args.pictures.mkdir(parents=True, exist_ok=True)
    rows = []
    only = {x for x in args.only.split(",") if x}
    for name, (pattern, body, own) in patterns().items():
        if only and name not in only:
            continue
        t = time.perf_counter()
        arranged = auto_arrange(pattern, body, reset=True)
        arrange_ms = (time.perf_counter() - t) * 1e3
        auto = _drape(args.out / f"{name}-auto.npz", arranged.pattern, body)
        q = plausibility(_mesh(auto), mannequin(body), np.linalg.norm(auto["v"][auto["s"][:, 0]] -
                                                                       auto["v"][auto["s"][:, 1]], axis=1))
        row = {"name": name, "panels": len(pattern.panels), "arrange_ms": arrange_ms, "q": q,
               "seconds": float(auto["seconds"]), "frames": int(auto["frames"]), "settled": bool(auto["settled"])}
        if own:
            mine = _drape(args.out / f"{name}-own.npz", pattern, body)
            jit = _drape(args.out / f"{name}-jitter.npz", pattern, body, jitter=0.001)
            row["auto_mm"] = float(np.linalg.norm(auto["v"] - mine["v"], axis=1).mean() * 1000)
            row["spread_mm"] = float(np.linalg.norm(jit["v"] - mine["v"], axis=1).mean() * 1000)
            row["own_q"] = plausibility(_mesh(mine), mannequin(body))
        if args.pictures:
            _picture(args.pictures / f"{name}.png", auto, body)
        rows.append(row)
        print(f"  {name}: {'plausible' if q.plausible else 'IMPLAUSIBLE'}", file=sys.stderr)
    print("| pattern | panels | arrange ms | drape s (frames) | area 3D/flat | stretch p95 | sharp folds | layered | "
          "inside body | seam gap mm (mean/max) | plausible | own placements plausible | auto vs own, mm | "
          "Newton spread (1 mm jitter), mm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        q = r["q"]
        a = q.area_ratio.values()
        own_q = r.get("own_q")
        print(f"| {r['name']} | {r['panels']} | {r['arrange_ms']:.0f} | {r['seconds']:.1f} ({r['frames']}"
              f"{'' if r['settled'] else ', not settled'}) | {min(a):.2f}-{max(a):.2f} | {q.stretch['p95']:.3f} | "
              f"{100 * q.sharp_folds:.1f}% | {100 * q.layered:.1f}% | {100 * q.inside_body:.2f}% | "
              f"{q.seam_gap_mm.get('mean', 0):.1f} / {q.seam_gap_mm.get('max', 0):.1f} | "
              f"{'yes' if q.plausible else 'no: ' + '; '.join(q.problems)} | "
              f"{'-' if own_q is None else ('yes' if own_q.plausible else 'no: ' + '; '.join(own_q.problems))} | "
              f"{r.get('auto_mm', float('nan')):.0f} | {r.get('spread_mm', float('nan')):.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

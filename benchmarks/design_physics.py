"""The physics of the design-space data: the Newton tee before and after the new body and sewing schedule, and
Newton's own spread per design family.

    python benchmarks/design_physics.py --data out/designs [--per-family 2] [--families outfit,trousers]

- The tee (``templates.make("tee")``): its plausibility report draped as the data were before (the manifold3d
  dress form, the old sewing schedule: no drag, full friction), on the realistic mannequin with the old schedule,
  and as the data are now (the realistic mannequin, the sewing schedule of :mod:`diffgi.garment.drape`,
  auto-arranged).
- Per family, for the first ``--per-family`` kept garments of ``--data``: the same arranged pattern draped again
  from its start moved by 1 mm noise; the mean vertex distance to the kept drape (cm).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def tee_rows() -> list[tuple[str, object, float]]:
    from dataclasses import replace

    from diffgi.garment import templates as T
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import DrapeSettings, drape
    from diffgi.garment.quality import plausibility

    old = replace(DrapeSettings(), sew_keep=1.0, sew_mu=DrapeSettings().body_mu)
    tee = T.make("tee")
    cases = [("before: dress form, old schedule, own placements", tee, mannequin(kind="dress_form"), old),
             ("realistic body, old schedule, own placements", tee, mannequin(), old),
             ("after: realistic body, new schedule, own placements", tee, mannequin(), DrapeSettings()),
             ("after: realistic body, new schedule, auto-arranged", auto_arrange(tee, reset=True).pattern,
              mannequin(), DrapeSettings())]
    rows = []
    for name, pattern, body, settings in cases:
        t = time.perf_counter()
        r = drape(pattern, body, settings)
        rows.append((name, plausibility(r.to_uvmesh(), body, r.seam_gap), time.perf_counter() - t))
    return rows


def spread_rows(data: Path, per_family: int, families: tuple[str, ...] = ()) -> list[tuple[str, list[float]]]:
    """Per family (``families``, or all), the mean vertex distance (cm) between kept drapes and the same arranged
    patterns (as stored) draped again from a start moved by 1 mm noise."""
    from diffgi.garment.body import mannequin
    from diffgi.garment.designs import FAMILIES
    from diffgi.garment.drape import cloth_mesh, drape
    from diffgi.garment.io.native import load_pattern
    from diffgi.garment.templates import Body
    from training.make_dataset import dataset_manifest, drape_settings

    manifest = dataset_manifest(data)
    settings = drape_settings(bool(manifest.get("coarse")))
    kept = [g for g in manifest["garments"] if g["status"] == "done"]
    out = []
    for family in families or FAMILIES:
        d = []
        for g in [g for g in kept if g["family"] == family][:per_family]:
            folder = data / "garments" / f"g{g['index']:06d}"
            pattern = load_pattern(folder / "pattern.json")
            stored = np.load(folder / "cloth.npz")["verts"]
            start = cloth_mesh(pattern, settings).xyz_v3
            start = start + np.random.default_rng(1).normal(0.0, 0.001, start.shape)
            again = drape(pattern, mannequin(Body(**g["design"]["body"])), settings, start_v3=start).verts_v3
            d.append(float(np.linalg.norm(again - stored, axis=1).mean() * 100))
        out.append((family, d))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None, help="a design-space dataset (for the spread)")
    ap.add_argument("--per-family", type=int, default=2)
    ap.add_argument("--families", default="", help="comma-separated families for the spread (default: all)")
    ap.add_argument("--skip-tee", action="store_true")
    args = ap.parse_args()
    if not args.skip_tee:
        print("| tee drape | sharp folds | stretch p95 | area 3D/flat | inside body | plausible | s |")
        print("|---|---|---|---|---|---|---|")
        for name, q, s in tee_rows():
            ratios = list(q.area_ratio.values())
            print(f"| {name} | {q.sharp_folds:.1%} | {q.stretch['p95']:.3f} | {min(ratios):.2f}-{max(ratios):.2f} | "
                  f"{q.inside_body:.2%} | {'yes' if q.plausible else 'no: ' + '; '.join(q.problems)} | {s:.1f} |")
    if args.data is not None:
        print("\n| family | garments | Newton spread, 1 mm jitter (cm, mean vertex distance) |")
        print("|---|---|---|")
        for family, d in spread_rows(args.data, args.per_family, tuple(f for f in args.families.split(",") if f)):
            print(f"| {family} | {len(d)} | {np.mean(d):.2f} ({', '.join(f'{x:.2f}' for x in d)}) |" if d else
                  f"| {family} | 0 | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

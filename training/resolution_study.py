"""TSDF vs occupancy geometry images across resolutions, without any VAE (the supplementary's Sec. S1).

    python -m training.resolution_study --out out/resolution_study
    python -m training.resolution_study --meshes my_garments/ --resolutions 64 128 256 --out out/rs

For every mesh and resolution the mesh is converted to a geometry image, then
turned back into a mesh twice: by differentiable marching squares on the TSDF
and by Omages-style tessellation of the occupancy (TSDF > 0, the pixel
centres inside a chart). Each is compared with the input by the Hausdorff
distance (shapes normalised so the input lies in [-1, 1]; samples of each
surface measured exactly against the other surface). Writes
``resolution_study.csv`` (one row per mesh and resolution),
``summary.csv`` (mean and std per resolution) and ``resolution_study.png``.

Default meshes: the shipped example skirt, seeded synthetic skirts, and the
GarmentCode fixtures placed flat when ``../shared/fixtures`` is present.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch

from diffgi.convert import find_meshes, mesh_to_gi
from diffgi.dms import extract
from diffgi.garment.io.garmentcode import flat_mesh
from diffgi.mesh import UVMesh
from diffgi.metrics import Normalisation, hausdorff, sample_surface, surface_hausdorff
from diffgi.obj_io import load_mesh
from diffgi.shapes import skirt_mesh
from diffgi.tessellate import tessellate

REPO = Path(__file__).resolve().parents[1]
RESOLUTIONS = (64, 128, 256, 512, 1024)


def default_meshes(n_synthetic: int = 4, seed: int = 0) -> list[tuple[str, UVMesh]]:
    """The example skirt, seeded random skirts, and the GarmentCode fixtures when present."""
    out = [("example_skirt", load_mesh(REPO / "resources" / "examples" / "skirt.obj"))]
    rng = np.random.default_rng(seed)
    for k in range(n_synthetic):
        out.append((
            f"skirt_{k}",
            skirt_mesh(waist=rng.uniform(60, 80), hem=rng.uniform(80, 160), length=rng.uniform(40, 90),
                       wrinkle=rng.uniform(0.5, 3.0), cutout=bool(k % 2), max_area=3.0),
        ))
    fixtures = REPO.parent / "shared" / "fixtures" / "garmentcode"
    if fixtures.is_dir():
        out += [(p.name.split("_spec")[0], flat_mesh(p)) for p in sorted(fixtures.glob("*_specification.json"))]
    return out


def study(
    meshes: list[tuple[str, UVMesh]], resolutions=RESOLUTIONS, samples: int = 20_000
) -> list[dict[str, float | str | int]]:
    """Hausdorff distance of the DMS (TSDF) and tessellation (occupancy) meshes, per mesh and resolution."""
    from tqdm import tqdm

    rows = []
    jobs = [(name, mesh, res) for name, mesh in meshes for res in resolutions]
    for name, mesh, res in tqdm(jobs, desc="resolution study", unit="GI"):
        gi = mesh_to_gi(mesh, resolution=res)
        tsdf, pos = torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position)
        row: dict[str, float | str | int] = {"mesh": name, "resolution": res}
        for label, out in (("tsdf", extract(tsdf, pos)), ("occupancy", tessellate(tsdf > 0, pos))):
            v = out.verts_v3.double().numpy()
            f = out.faces_f3.numpy()
            if len(f):
                row[f"hd_{label}"] = surface_hausdorff(v, f, mesh.verts_v3, mesh.faces_f3, samples)
                norm = Normalisation.of(mesh.verts_v3)
                row[f"hd_samples_{label}"] = hausdorff(
                    norm(sample_surface(v, f, samples, seed=2)),
                    norm(sample_surface(mesh.verts_v3, mesh.faces_f3, samples, seed=3)),
                )
            else:
                row[f"hd_{label}"] = row[f"hd_samples_{label}"] = np.inf
            row[f"verts_{label}"] = len(v)
        rows.append(row)
    return rows


def summarise(rows: list[dict], resolutions) -> list[dict[str, float]]:
    """Mean and standard deviation of each representation's Hausdorff distance per resolution."""
    out = []
    for res in resolutions:
        sel = [r for r in rows if r["resolution"] == res]
        item: dict[str, float] = {"resolution": res, "meshes": len(sel)}
        for key in ("hd_tsdf", "hd_occupancy", "hd_samples_tsdf", "hd_samples_occupancy"):
            vals = np.array([r[key] for r in sel], dtype=float)
            item[f"{key}_mean"] = float(vals.mean())
            item[f"{key}_std"] = float(vals.std())
        out.append(item)
    return out


def _write_csv(path: Path, rows: list[dict]) -> None:
    from diffgi.atomic import atomic_path

    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def plot(summary: list[dict], path: Path) -> None:
    """Hausdorff distance vs resolution (exact surface distances, and sample-to-sample), as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from diffgi.atomic import atomic_path

    res = np.array([s["resolution"] for s in summary])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=120, sharey=True)
    titles = ("samples vs the other surface (exact)", "samples vs samples")
    for ax, prefix, title in zip(axes, ("hd_", "hd_samples_"), titles, strict=True):
        for label, colour in (("tsdf", "tab:blue"), ("occupancy", "tab:red")):
            mean = np.array([s[f"{prefix}{label}_mean"] for s in summary])
            std = np.array([s[f"{prefix}{label}_std"] for s in summary])
            name = "TSDF + DMS" if label == "tsdf" else "occupancy + tessellation"
            ax.plot(res, mean, "o-", color=colour, label=name)
            ax.fill_between(res, np.maximum(mean - std, 1e-6), mean + std, color=colour, alpha=0.2)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xticks(res, [str(r) for r in res])
        ax.set_xlabel("geometry image resolution")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("Hausdorff distance (shape in [-1, 1])")
    axes[0].legend()
    fig.suptitle(f"Reconstruction without a VAE, {summary[0]['meshes']} meshes (mean, one std band)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns the exit code."""
    parser = argparse.ArgumentParser(prog="resolution_study", description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", type=Path, nargs="*", help="mesh files or folders (default: see above)")
    parser.add_argument("--resolutions", type=int, nargs="+", default=list(RESOLUTIONS))
    parser.add_argument("--samples", type=int, default=20_000, help="surface samples per mesh")
    parser.add_argument("--out", type=Path, default=Path("out/resolution_study"))
    args = parser.parse_args(argv)
    try:
        if args.meshes:
            files = []
            for p in args.meshes:
                files += find_meshes(p) if p.is_dir() else [p]
            meshes = [(f.stem, load_mesh(f)) for f in files]
        else:
            meshes = default_meshes()
        if not meshes:
            raise ValueError("no meshes to study")
        rows = study(meshes, args.resolutions, args.samples)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"resolution_study: error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows, args.resolutions)
    _write_csv(args.out / "resolution_study.csv", rows)
    _write_csv(args.out / "summary.csv", summary)
    plot(summary, args.out / "resolution_study.png")
    for prefix, what in (("hd_", "exact surface distances"), ("hd_samples_", f"{args.samples} samples vs samples")):
        print(f"Hausdorff distance, {what}")
        print(f"{'res':>5} {'TSDF + DMS':>22} {'occupancy + tessellation':>28}  TSDF better")
        for s in summary:
            t, o = s[f"{prefix}tsdf_mean"], s[f"{prefix}occupancy_mean"]
            better = "yes" if t < o else "no"
            print(f"{s['resolution']:5d} {t:11.5f} +- {s[prefix + 'tsdf_std']:.5f} "
                  f"{o:16.5f} +- {s[prefix + 'occupancy_std']:.5f}  {better}")
    print(f"wrote {args.out}/resolution_study.csv, summary.csv, resolution_study.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())

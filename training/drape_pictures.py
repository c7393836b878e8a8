"""Side-by-side pictures of held-out garments: the pattern, its physics drape and the learned drape.

    python -m training.drape_pictures runs/drape_pipeline --data data/synthetic --split test --n 4 \\
        --out docs/learned-drapes.png

One row per garment (the first ``--n`` of the split): the pattern's panels as
the pipeline lays them out on its canvas (sewn stretches drawn thick), the
physics drape ``drape.obj`` and the learned drape (seed ``--seed`` plus the
garment's position, welded), both rendered with pyvista off screen from the
same front camera with the mannequin, one colour per panel in all three. The
mannequin is the garment's own body when its manifest seed reproduces the
pattern (synthetic datasets), else the default body. Each row's title gives
the family, the garment folder and its mean vertex error
(:func:`training.drape_eval.vertex_error`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

COL_W, ROW_H, DPI = 320, 420, 100  # pixels of one picture cell; the PNG is (n ROW_H) x (3 COL_W)
CAMERA = [(0.0, 1.1, 2.7), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)]  # front, as training/drape_gallery.py
SIDE = [(2.7, 1.1, 0.6), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0)]


def _colour(k: int) -> np.ndarray:
    """The RGB (0..1) of panel ``k``: matplotlib's tab10."""
    from matplotlib import colormaps

    return np.asarray(colormaps["tab10"](k % 10)[:3])


def _body(entry: dict, pattern):
    """The garment's own mannequin: the body its design records, or the one its manifest seed gives when that
    reproduces the pattern (template sets), else the default one."""
    from diffgi.garment import templates
    from diffgi.garment.body import mannequin
    from diffgi.garment.io.native import pattern_to_dict
    from training.garment_body import recorded_body

    recorded = recorded_body(entry)
    if recorded is not None:
        return mannequin(recorded)
    if "seed" in entry:
        try:
            _, body, _, again = templates.sample(seed=int(entry["seed"]))
            if pattern_to_dict(again) == pattern_to_dict(pattern):
                return mannequin(body)
        except (ValueError, TypeError):
            pass
    return mannequin()


def render(mesh, body, panel_names: list[str], size: tuple[int, int] = (COL_W, ROW_H), camera=CAMERA) -> np.ndarray:
    """``(H, W, 3)`` uint8 view (default: front; :data:`SIDE`) of a garment (one colour per panel, by
    ``panel_names``) on a body."""
    import pyvista as pv

    def poly(v, f):
        return pv.PolyData(np.asarray(v, dtype=np.float64), np.c_[np.full(len(f), 3), f].ravel())

    index = np.array([panel_names.index(g) if g in panel_names else len(panel_names) for g in mesh.group_names])
    cloth = poly(mesh.verts_v3, mesh.faces_f3)
    cloth.cell_data["rgb"] = (np.stack([_colour(k) for k in index[mesh.face_groups_f]]) * 255).astype(np.uint8)
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    try:
        plotter.set_background("white")
        plotter.add_mesh(poly(body.verts_v3, body.faces_f3), color="wheat")
        plotter.add_mesh(cloth, scalars="rgb", rgb=True, smooth_shading=True)
        plotter.camera_position = camera
        return np.asarray(plotter.screenshot(return_img=True))[..., :3]
    finally:
        plotter.close()


def save_png(fig, out: str | Path, dpi: int = DPI) -> Path:
    """Write a matplotlib figure to ``out`` as PNG, atomically (the folder made if needed); returns ``out``."""
    from diffgi.atomic import atomic_path

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return out


def draw_pattern(ax, pattern, layout) -> None:
    """The panels on the pipeline's canvas (pixels, y down), one colour each, sewn stretches thick."""
    from diffgi.garment.curves import resample

    for k, panel in enumerate(pattern.panels):
        xy = layout.uv_to_canvas(panel.outline(), np.full(len(panel.outline()), k))
        ax.fill(xy[:, 0], xy[:, 1], color=_colour(k), alpha=0.55, lw=0.8, ec="black")
        c = xy.mean(axis=0)
        ax.text(c[0], c[1], panel.name, ha="center", va="center", fontsize=6)
    for s in pattern.seams:
        for name, edge, rng in ((s.panel_a, s.edge_a, s.range_a), (s.panel_b, s.edge_b, s.range_b)):
            k = pattern.panel_names.index(name)
            pts = resample(pattern.panel(name).edge_points(edge), np.linspace(rng[0], rng[1], 32))
            xy = layout.uv_to_canvas(pts, np.full(len(pts), k))
            ax.plot(xy[:, 0], xy[:, 1], color="black", lw=2.0, solid_capstyle="butt")
    ax.set_xlim(0, layout.resolution)
    ax.set_ylim(layout.resolution, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def make_pictures(pipeline: str | Path, data: str | Path, out: str | Path, split: str = "test", n: int = 4,
                  seed: int = 0, steps: int | None = None, progress: bool = True) -> list[float]:
    """Write the picture (PNG, atomically) of the first ``n`` garments; their mean vertex errors in cm.

    Raises:
        FileNotFoundError: no pipeline or dataset there.
        ValueError: ``n < 1``, an empty split, or a pipeline of another kind.
    """
    from matplotlib.figure import Figure
    from tqdm import tqdm

    from diffgi.garment.io.native import load_pattern
    from diffgi.obj_io import read_obj
    from diffgi.pipeline import DrapePipeline
    from training.drape_eval import held_out, vertex_error

    if n < 1:
        raise ValueError(f"--n must be at least 1, got {n}")
    pipe = DrapePipeline.from_pretrained(pipeline)
    garments = held_out(data, split, n)
    fig = Figure(figsize=(3 * COL_W / DPI, len(garments) * ROW_H / DPI), dpi=DPI)
    rows = fig.subfigures(len(garments), 1, squeeze=False)[:, 0]
    errors = []
    for i, (folder, entry) in enumerate(tqdm(garments, desc="pictures", unit="garment", disable=not progress)):
        pattern = load_pattern(folder / "pattern.json")
        physics = read_obj(folder / "drape.obj")
        body = _body(entry, pattern)
        pipe.body = body  # pushed out of the body it is shown on
        result = pipe(pattern, seed=seed + i, steps=steps)
        err = float(np.nanmean(vertex_error(result.mesh, physics))) * 100
        errors.append(err)
        axes = rows[i].subplots(1, 3)
        rows[i].subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.88, wspace=0.06)
        rows[i].suptitle(f"{entry.get('family', 'garment')} ({folder.name}): mean vertex error {err:.2f} cm",
                         fontsize=9)
        draw_pattern(axes[0], pattern, result.layout)
        for ax, mesh, title in ((axes[1], physics, "physics drape"), (axes[2], result.mesh, "learned drape")):
            ax.imshow(render(mesh, body, pattern.panel_names))
            ax.set_axis_off()
            ax.set_title(title, fontsize=8)
        axes[0].set_title("pattern", fontsize=8)
    save_png(fig, out)
    return errors


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="drape_pictures", description=__doc__.splitlines()[0])
    parser.add_argument("pipeline", type=Path, help="a DrapePipeline folder (pipeline.json, vae/, generator/)")
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (manifest.json, garments/)")
    parser.add_argument("--split", choices=["train", "val", "test", "all"], default="test")
    parser.add_argument("--n", type=int, default=4, help="garments (rows)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of the first garment")
    parser.add_argument("--steps", type=int, help="sampler steps (default: the pipeline's)")
    parser.add_argument("--out", type=Path, default=Path("docs/learned-drapes.png"))
    args = parser.parse_args(argv)
    try:
        errors = make_pictures(args.pipeline, args.data, args.out, args.split, args.n, args.seed, args.steps)
    except (ValueError, FileNotFoundError) as exc:
        print(f"drape_pictures: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({len(errors)} garments, mean vertex error {np.mean(errors):.2f} cm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

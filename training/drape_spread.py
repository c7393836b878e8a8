"""The physics drape's own spread: the same pattern draped again from a start moved by a millimetre.

    python -m training.drape_spread --data data/synthetic --split test --jitter-mm 1

The learned drape is scored against one Newton drape per pattern
(:mod:`training.drape_eval`). That drape is one outcome of a simulation that
may be sensitive to its start: cloth that buckles or swings can settle into
another fold. This measures that sensitivity. Every garment of a split is
draped again, with its own body and the dataset's settings
(:func:`training.make_dataset.drape_settings`), from the pattern's placement
moved by seeded Gaussian noise of ``jitter`` metres per coordinate, and the
second drape is scored against the stored one with the same vertex error as
the learned drape (:func:`~training.drape_eval.vertex_error`, the same pattern
point on both). With ``jitter = 0`` the drape is made again exactly (the
engine is deterministic), so what a jitter gives is the spread of the physics,
a floor below which a score against one physics drape says little.

``--mean-of K`` scores the vertex mean of ``K`` such drapes (noise seeds
``seed .. seed + K - 1``; one cloth mesh, so the vertices correspond) instead:
what a prediction of the average drape, the best a deterministic predictor can
aim for, would score against the stored one.

``--through PIPELINE`` sends that drape (one jittered drape, or the mean of
``K``) through a :class:`~diffgi.pipeline.DrapePipeline`'s VAE before it is
scored: rasterised into a geometry image, encoded, decoded, welded, relaxed and
pushed out as the pipeline does (:func:`~training.drape_eval.encoded_mesh`), and
scored with every column of ``evaluate --task drape``. With ``--mean-of K`` that
is the score of a generator whose latent is exactly that of the average physics
drape; with ``K = 1``, of one that samples the physics' own spread exactly. What
the pipeline's generator cannot beat unless its VAE improves.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

SPREAD_COLUMNS = ("vertex error (cm)", "p95 vertex error (cm)", "panel shift (cm)", "within panels (cm)")  # cm


def redrape(entry: dict, coarse: bool, jitter_m: float, seed: int = 1, sampler: str = "templates",
            families: tuple[str, ...] = (), folder: Path | None = None):
    """A garment of a dataset draped again, its start moved by ``N(0, jitter_m^2)`` per coordinate.

    Args:
        entry: the garment's manifest entry: the pattern in ``folder`` and the body its design records are draped
            again where both are there (what the dataset draped, whatever the design space has become since);
            otherwise its ``seed`` gives them.
        coarse: the dataset's ``coarse`` flag (its drape settings).
        jitter_m: the noise's standard deviation in metres (``0``: the stored drape's own start).
        seed: the noise seed.
        sampler, families: the dataset's sampler and the families of the garment's range
            (:func:`training.family_ranges.families_of`).
        folder: the garment's folder (its ``pattern.json``).

    Returns:
        The drape as a :class:`~diffgi.mesh.UVMesh` (pattern-cm UVs, one group per panel).

    Raises:
        ValueError: a negative jitter.
        DrapeError: the simulation failed.
    """
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import cloth_mesh, drape
    from training.make_dataset import drape_settings, sampled_garment

    if not jitter_m >= 0:
        raise ValueError(f"the jitter must be >= 0 metres, got {jitter_m}")
    from training.garment_body import recorded_body

    body = recorded_body(entry)
    if folder is not None and body is not None and (Path(folder) / "pattern.json").is_file():
        from diffgi.garment.io.native import load_pattern

        pattern = load_pattern(Path(folder) / "pattern.json")
    else:
        _, body, _, pattern = sampled_garment(int(entry["seed"]), sampler, families)
    settings = drape_settings(coarse)
    start = cloth_mesh(pattern, settings).xyz_v3
    start = start + np.random.default_rng(seed).normal(scale=jitter_m, size=start.shape)
    return drape(pattern, mannequin(body), settings, start_v3=start).to_uvmesh()


def physics_spread(data: str | Path, split: str = "test", jitter_mm: float = 1.0, limit: int = 0, seed: int = 1,
                   progress: bool = True, mean_of: int = 1, through: str | Path | None = None,
                   samples: int = 100_000,
                   tags: tuple[str, ...] = ()) -> tuple[dict[str, float], list[tuple[str, str, dict[str, float]]]]:
    """Drape every garment of a split again from a jittered start; the means and ``(folder, family, row)`` rows.

    With ``mean_of = K`` each row scores the vertex mean of ``K`` drapes (noise seeds ``seed`` to
    ``seed + K - 1``). With ``through`` (a pipeline folder) that drape is first encoded and decoded
    by the pipeline (:func:`~training.drape_eval.encoded_mesh`) and the row has every column of
    :func:`~training.drape_eval.score_drape` (``samples`` surface points for CD, HD and BCD). ``tags`` are
    held-out tags (:func:`~training.drape_eval.held_out`; ``split = "held_out"`` drapes their garments).

    Raises:
        FileNotFoundError: no dataset or pipeline there, or a garment without its drape.
        ValueError: an unknown or empty split, a negative jitter, ``mean_of < 1``, or a garment whose
            pattern its seed no longer makes (the templates changed since the dataset was made).
    """
    import json

    from tqdm import tqdm

    from diffgi.garment.io.native import load_pattern
    from diffgi.obj_io import read_obj
    from diffgi.pipeline import DrapePipeline
    from training.drape_eval import encoded_mesh, held_out, score_drape, vertex_columns
    from training.family_ranges import families_of, family_ranges
    from training.recon import mean_scores

    if not jitter_mm >= 0:
        raise ValueError(f"the jitter must be >= 0 mm, got {jitter_mm}")
    if mean_of < 1:
        raise ValueError(f"mean_of must be at least 1 drape, got {mean_of}")
    garments = held_out(data, split, limit, tags)  # checks the dataset and the split
    manifest = json.loads((Path(data) / "manifest.json").read_text())
    coarse = bool(manifest.get("coarse", False))
    sampler, ranges = manifest.get("sampler", "templates"), family_ranges(manifest)
    pipe = None if through is None else DrapePipeline.from_pretrained(through)
    rows = []
    for folder, entry in tqdm(garments, desc=f"physics spread ({split})", unit="garment",
                              disable=not progress):
        reference = read_obj(folder / "drape.obj")
        fams = families_of(ranges, entry.get("index", 0))
        drapes = [redrape(entry, coarse, jitter_mm / 1000.0, seed + k, sampler, fams, folder) for k in range(mean_of)]
        mesh = replace(drapes[0], verts_v3=np.mean([d.verts_v3 for d in drapes], axis=0))
        if sorted(mesh.group_names) != sorted(reference.group_names):
            raise ValueError(f"{folder}: its seed makes the panels {mesh.group_names}, the stored drape has "
                             f"{reference.group_names}; the templates changed since the dataset was made")
        if pipe is None:
            row = vertex_columns(mesh, reference)
        else:
            pattern = load_pattern(folder / "pattern.json")
            result = encoded_mesh(pipe, mesh, pattern, seed)
            row = {k: v for k, v in score_drape(result, reference, pattern, samples, seed).items()
                   if k != "latency (ms)"}
        rows.append((folder.name, entry.get("family", ""), {**row, "empty": 0.0}))
    return {**mean_scores([r for _, _, r in rows]), "garments": float(len(rows))}, rows


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    from training.data import split_tags
    from training.recon import markdown_table

    parser = argparse.ArgumentParser(prog="drape_spread", description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (manifest.json, garments/)")
    parser.add_argument("--split", choices=["train", "val", "test", "all", "held_out"], default="test")
    parser.add_argument("--held-out", default="", metavar="TAGS",
                        help="comma-separated held-out tags: their garments leave the other splits for held_out")
    parser.add_argument("--jitter-mm", type=float, default=1.0, help="noise on the start positions (mm, std)")
    parser.add_argument("--limit", type=int, default=0, help="the first N garments only (0: all)")
    parser.add_argument("--seed", type=int, default=1, help="noise seed")
    parser.add_argument("--mean-of", type=int, default=1, help="score the vertex mean of this many jittered drapes")
    parser.add_argument("--through", type=Path, help="a drape pipeline folder: score the drape encoded and "
                        "decoded by its VAE (what its generator could reach at best)")
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per mesh (--through)")
    parser.add_argument("--out", type=Path, help="also write the table (Markdown) here")
    args = parser.parse_args(argv)
    try:
        means, rows = physics_spread(args.data, args.split, args.jitter_mm, args.limit, args.seed,
                                     mean_of=args.mean_of, through=args.through, samples=args.samples,
                                     tags=split_tags(args.held_out))
    except (ValueError, FileNotFoundError) as exc:
        print(f"drape_spread: error: {exc}", file=sys.stderr)
        return 2
    what = f"start jittered {args.jitter_mm:g} mm" + (f", mean of {args.mean_of} drapes" if args.mean_of > 1 else "")
    columns = SPREAD_COLUMNS
    if args.through is not None:
        from training.drape_eval import COLUMNS

        what += ", encoded and decoded"
        columns = tuple(c for c in COLUMNS if c not in ("latency (ms)", "plausible"))
    table = markdown_table([(f"{name} ({family})", row) for name, family, row in rows]
                           + [(f"mean ({len(rows)} garments, {what})", means)], columns, first="garment")
    print(table)
    if args.out is not None:
        from diffgi.atomic import write_text_atomic

        write_text_atomic(args.out, table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

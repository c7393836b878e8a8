"""Score the pipelines of garments without a pattern: image to 3D (the paper's Table 4 form) and label samples.

    python -m training.free_eval image resources/weights/image --data data/designs --split test --held-out outfit
    python -m training.free_eval label resources/weights/label --data data/designs --per-class 8

``image``: every garment of ``--split`` (never trained on), and those of the ``--held-out`` families (never seen as
a class), is rendered to its front normal map at the pipeline's image size, as training rendered them
(:func:`training.latents.front_normals`), or with ``--photo`` to its photo-like render
(:mod:`training.common.image_augment`, a look seeded by the garment); the pipeline generates a garment from it
(seed ``--seed`` plus the garment's position), and its mesh (welded and finished, as ``diffgi generate`` writes it)
is scored against the DMS mesh of the garment's geometry image: CD (x1e-3), F1 (at 0.01), HD and BCD, normalised by
the reference (:func:`diffgi.metrics.compare_meshes`), mean and standard deviation per family and for all, with how
whole the samples are (:mod:`diffgi.wholeness`) beside the ground truth's own wholeness.

``label``: ``--per-class`` samples of every class the model trained on (seeds ``0, 100, 200, ...``: ``--tries``
seeds apart), each scored against its
nearest garment of ``--split`` (least CD) with the same metrics, how often that garment is of the sampled class,
and wholeness.

``label --by-pattern DRAPE``: each sample a design of the class drawn from the design space and draped by the drape
pipeline ``DRAPE`` (:mod:`diffgi.label_by_pattern`), scored the same way.

``--tries N`` draws up to N seeds per sample and keeps the first whole one (default 1: every sample as drawn, whatever
the pipeline's own ``tries``). ``--out FILE`` also writes the Markdown (atomically); ``--json FILE`` the per-garment
rows.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from diffgi import metrics
from diffgi.atomic import write_text_atomic
from diffgi.dms import extract
from diffgi.geometry_image import GeometryImage
from diffgi.mesh import UVMesh
from diffgi.wholeness import wholeness_of
from training.data import garment_folder, in_split, split_tags

WHOLE_COLUMNS = ("whole", "pieces", "stray", "folds", "spread", "layered")
FIT_COLUMNS = ("garment", "fits", "outside", "missed")  # diffgi.garment_regions; garment: whole and fits
COLUMNS = ("garments", "CD (1e-3)", "F1", "HD", "BCD", *FIT_COLUMNS, *WHOLE_COLUMNS)
SPREAD = ("CD (1e-3)", "CD-NN (1e-3)", "F1", "HD", "BCD")  # printed as mean ± standard deviation, as the paper
LABEL_COLUMNS = ("samples", "CD-NN (1e-3)", "F1", "HD", "BCD", "NN same class", *FIT_COLUMNS, *WHOLE_COLUMNS)
PERCENT = ("whole", "NN same class", "garment", "fits")


def _dms(gi: GeometryImage):
    """The DMS mesh of a geometry image (metres), its charts kept apart."""
    return extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position), torch.from_numpy(gi.chart))


def _arrays(mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(V, 3)`` float64 positions and ``(F, 3)`` faces of a :class:`~diffgi.mesh.UVMesh` or a DMS mesh."""
    if isinstance(mesh, UVMesh):
        return np.asarray(mesh.verts_v3, dtype=np.float64), np.asarray(mesh.faces_f3)
    return mesh.verts_v3.detach().double().numpy(), mesh.faces_f3.numpy()


def _scores(pred, ref, samples: int) -> dict[str, float]:
    """CD, F1, HD and BCD of one mesh against another (NaN for an empty one)."""
    (pv, pf), (rv, rf) = _arrays(pred), _arrays(ref)
    if len(pf) == 0:
        return {"CD (1e-3)": math.nan, "F1": math.nan, "HD": math.nan, "BCD": math.nan}
    s = metrics.compare_meshes(pv, pf, rv, rf, n=samples, with_emd=False).as_row()
    return {k: float(s[k]) for k in ("CD (1e-3)", "F1", "HD", "BCD")}


def _whole(mesh) -> dict[str, float]:
    if len(mesh.faces_f3) == 0:
        return {"whole": 0.0, **{k: math.nan for k in WHOLE_COLUMNS[1:]}}
    w = wholeness_of(mesh)
    return {"whole": float(w.whole), "pieces": float(w.pieces), "stray": w.stray_share, "folds": w.folds,
            "spread": w.spread, "layered": w.layered}


def _fit(regions, label: str | None, mesh, whole: float) -> dict[str, float]:
    """How a mesh fits the regions of class ``label`` (:mod:`diffgi.garment_regions`) and whether it is a garment
    (whole and fitting); NaN where it cannot be checked (no regions, no class, a class they do not hold)."""
    v, f = _arrays(mesh)
    fit = regions.fit_of_class(label, v, f) if regions is not None else None
    if fit is None:
        return {k: math.nan for k in FIT_COLUMNS}
    return {"garment": float(bool(whole) and fit.fits), "fits": float(fit.fits), "outside": fit.outside,
            "missed": fit.missed}


def _garments(data: Path, split: str, held_out: tuple[str, ...], only_held_out: bool = False) -> list[dict]:
    """The finished garments of ``split`` without the ``held_out`` tags, or (``only_held_out``) every finished
    garment with one of them, whatever its split; each entry with its ``position`` in the manifest."""
    manifest = data / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"{data}: no manifest.json; give the dataset folder")
    out = []
    for pos, e in enumerate(json.loads(manifest.read_text())["garments"]):
        if e.get("status") != "done":
            continue
        if in_split(e, "held_out" if only_held_out else split, held_out):
            out.append({**e, "position": pos})
    return out


def _mean_rows(rows: list[dict[str, float]], columns: tuple[str, ...]) -> dict[str, float]:
    """Means over rows, NaNs left out (``garments``/``samples``: the count)."""
    out = {}
    for c in columns:
        if c in ("garments", "samples"):
            out[c] = float(len(rows))
            continue
        vals = [r[c] for r in rows if c in r and not math.isnan(r[c])]
        out[c] = float(np.mean(vals)) if vals else math.nan
        if c in SPREAD:
            out[f"{c} std"] = float(np.std(vals)) if len(vals) > 1 else math.nan
    return out


def markdown(table: list[tuple[str, dict[str, float]]], columns: tuple[str, ...], first: str) -> str:
    """A Markdown table, one row per ``(name, values)``."""
    lines = [f"| {first} | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for name, v in table:
        cells = []
        for c in columns:
            x = v.get(c, math.nan)
            spread = v.get(f"{c} std", math.nan)
            cells.append("-" if math.isnan(x) else f"{int(x)}" if c in ("garments", "samples") else
                         f"{x:.0%}" if c in PERCENT else
                         f"{x:.3f}" if math.isnan(spread) else f"{x:.3f} ± {spread:.3f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def front_view(gi: GeometryImage, size: int, photo: bool, seed: int) -> np.ndarray:
    """``(S, S, 3)`` uint8: a geometry image's front normal map as training rendered it, or its photo-like render
    in a look drawn from ``seed``."""
    from diffgi.models.gi_tensor import to_tensor
    from training.common.image_augment import photo_like, random_looks
    from training.latents import front_normals

    normals = front_normals(to_tensor(gi, "body"), size)  # (3, S, S): the shipped VAE's frame, as the cache had it
    if not photo:
        return normals.permute(1, 2, 0).numpy()
    colour, light, backdrop = random_looks(1, torch.Generator().manual_seed(seed))
    shaded = photo_like(normals[None], colour, light, backdrop)[0]
    return (shaded * 255.0 + 0.5).clamp(0, 255).to(torch.uint8).permute(1, 2, 0).numpy()


def evaluate_image(folder: str | Path, data: str | Path, split: str = "test", held_out: tuple[str, ...] = (),
                   seed: int = 0, steps: int | None = None, guidance: float | None = None, samples: int = 20_000,
                   photo: bool = False, limit: int = 0, tries: int = 1,
                   progress: bool = True) -> tuple[list[tuple[str, dict[str, float]]], list[dict]]:
    """Image-to-3D scores per family (see the module docstring): ``(table, per-garment rows)``.

    Raises:
        FileNotFoundError: no pipeline or dataset there.
        ValueError: an empty selection.
    """
    from diffgi.pipeline import ImagePipeline

    data = Path(data)
    pipe = ImagePipeline.from_pretrained(folder)
    size = pipe.image_size
    chosen = [("split", e) for e in _garments(data, split, held_out)]
    chosen += [("held out", e) for e in _garments(data, split, held_out, only_held_out=True)] if held_out else []
    chosen = chosen[:limit] if limit > 0 else chosen
    if not chosen:
        raise ValueError(f"{data}: no finished garments in the {split!r} split")
    rows = []
    for group, e in tqdm(chosen, desc=f"image to 3D ({split})", unit="garment", disable=not progress):
        gi = GeometryImage.load(garment_folder(data, e) / "gi.exr")
        image = front_view(gi, size, photo, e["position"])
        result = pipe(image, seed=seed + e["position"], steps=steps, guidance=guidance, tries=tries)
        pred, ref = result.mesh, _dms(gi)  # what the pipeline gives (welded, finished), against the ground truth
        whole, truth = _whole(pred), _whole(ref)
        family = e.get("family", "")
        rows.append({"position": e["position"], "family": family, "group": group, "class": result.garment_class,
                     **_scores(pred, ref, samples), **whole, **_fit(pipe.regions, result.garment_class, pred,
                                                                   whole["whole"]),
                     **{f"truth {k}": v for k, v in {**truth, **_fit(pipe.regions, family, ref, truth["whole"])}
                        .items()}})
    table = []
    for family in sorted({r["family"] for r in rows if r["group"] == "split"}):
        table.append((family, _mean_rows([r for r in rows if r["family"] == family and r["group"] == "split"],
                                         COLUMNS)))
    split_rows = [r for r in rows if r["group"] == "split"]
    if split_rows:
        table.append((f"all ({split})", _mean_rows(split_rows, COLUMNS)))
    held = [r for r in rows if r["group"] == "held out"]
    if held:
        table.append((f"held out ({', '.join(held_out)})", _mean_rows(held, COLUMNS)))
    return table + truth_rows(rows, split, held_out), rows


def truth_rows(rows: list[dict], split: str, held_out: tuple[str, ...]) -> list[tuple[str, dict[str, float]]]:
    """The wholeness of the ground truth's own DMS meshes, for the split's garments and for the held-out ones."""
    out = []
    for group, name in (("split", split), ("held out", ", ".join(held_out))):
        truth = [{k: r[f"truth {k}"] for k in (*FIT_COLUMNS, *WHOLE_COLUMNS)} for r in rows if r["group"] == group]
        if truth:
            out.append((f"ground truth ({name})", _mean_rows(truth, (*FIT_COLUMNS, *WHOLE_COLUMNS))))
    return out


def evaluate_label(folder: str | Path, data: str | Path, split: str = "test", per_class: int = 8, seed: int = 0,
                   steps: int | None = None, guidance: float | None = None, samples: int = 20_000, tries: int = 1,
                   progress: bool = True, by_pattern: str | Path | None = None
                   ) -> tuple[list[tuple[str, dict[str, float]]], list[dict]]:
    """Label sample scores per class against the nearest garment of ``split`` (see the module docstring).

    ``by_pattern``: a drape pipeline folder; each sample is then a design of the class draped by it
    (:func:`diffgi.label_by_pattern.garment_by_pattern`) instead of the label pipeline's, for the label pipeline's
    classes and judged by its regions.

    Raises:
        FileNotFoundError: no pipeline or dataset there.
        ValueError: ``per_class < 1`` or an empty split.
    """
    from diffgi.pipeline import DrapePipeline, LabelPipeline

    if per_class < 1:
        raise ValueError(f"--per-class must be at least 1, got {per_class}")
    data = Path(data)
    pipe = LabelPipeline.from_pretrained(folder)
    drape = DrapePipeline.from_pretrained(by_pattern) if by_pattern is not None else None
    refs = [(e.get("family", ""), _dms(GeometryImage.load(garment_folder(data, e) / "gi.exr")))
            for e in _garments(data, split, ())]
    if not refs:
        raise ValueError(f"{data}: no finished garments in the {split!r} split")
    pools = []  # each reference's surface samples and its normalisation, for the nearest-garment search
    for _, ref in refs:
        v, f = _arrays(ref)
        norm = metrics.Normalisation.of(v)
        pools.append((norm, norm(metrics.sample_surface(v, f, samples // 4, 1))))
    labels = [x for x in pipe.config.labels if x not in pipe.config.untrained]
    if drape is not None:
        from diffgi.label_by_pattern import design_families

        labels = [x for x in labels if x in design_families()]
        if not labels:
            raise ValueError(f"none of the classes {', '.join(pipe.config.labels)} is a design family "
                             f"({', '.join(design_families())}); --by-pattern has nothing to design")
    rows = []
    cells = [(name, k) for name in labels for k in range(per_class)]
    for name, k in tqdm(cells, desc="label samples", unit="sample", disable=not progress):
        if drape is None:
            result = pipe(name, seed=seed + 100 * k, steps=steps, guidance=guidance, tries=tries)
        else:
            from diffgi.label_by_pattern import garment_by_pattern

            result = garment_by_pattern(drape, name, seed + 100 * k, tries, pipe.regions).result
        pred = result.mesh
        whole = _whole(pred)
        row = {"label": name, "seed": seed + 100 * k, "tries": result.timings.get("tries", 1.0), **whole,
               **_fit(pipe.regions, name, pred, whole["whole"])}
        if len(pred.faces_f3):
            v, f = _arrays(pred)
            pts = metrics.sample_surface(v, f, samples // 4, 0)
            cds = [metrics.chamfer(norm(pts), r) for norm, r in pools]
            j = int(np.argmin(cds))
            row.update(_scores(pred, refs[j][1], samples))
            row["CD-NN (1e-3)"] = row.pop("CD (1e-3)")
            row["NN same class"] = float(refs[j][0] == name)
            row["nearest"] = j
        rows.append(row)
    table = [(name, _mean_rows([r for r in rows if r["label"] == name], LABEL_COLUMNS)) for name in labels]
    table.append(("all", _mean_rows(rows, LABEL_COLUMNS)))
    return table, rows


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="free_eval", description=__doc__.splitlines()[0])
    parser.add_argument("task", choices=["image", "label"])
    parser.add_argument("folder", type=Path, help="an ImagePipeline or LabelPipeline folder")
    parser.add_argument("--data", type=Path, required=True, help="the dataset folder (with manifest.json)")
    parser.add_argument("--split", default="test", choices=["train", "val", "test"])
    parser.add_argument("--held-out", default="", metavar="TAGS", help="image: also score these held-out families")
    parser.add_argument("--per-class", type=int, default=8, help="label: samples per class")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, help="sampler steps (default: the pipeline's)")
    parser.add_argument("--guidance", type=float, help="classifier-free guidance (default: the pipeline's)")
    parser.add_argument("--samples", type=int, default=20_000, help="surface samples per mesh for the metrics")
    parser.add_argument("--photo", action="store_true", help="image: photo-like renders instead of normal maps")
    parser.add_argument("--limit", type=int, default=0, help="image: at most this many garments (0: all)")
    parser.add_argument("--by-pattern", type=Path, metavar="DRAPE", help="label: a drape pipeline folder; each "
                        "sample is a design of the class draped by it (diffgi.label_by_pattern)")
    parser.add_argument("--tries", type=int, default=1, help="samples drawn per garment, the first whole one kept "
                        "(1: every sample as drawn, whatever the pipeline's own setting)")
    parser.add_argument("--out", type=Path, help="also write the Markdown table here")
    parser.add_argument("--json", type=Path, help="write the per-garment rows here")
    args = parser.parse_args(argv)
    try:
        if args.task == "image":
            table, rows = evaluate_image(args.folder, args.data, args.split, split_tags(args.held_out), args.seed,
                                         args.steps, args.guidance, args.samples, args.photo, args.limit, args.tries)
            text = markdown(table, COLUMNS, "Garments")
            text += (f"\n\n{'Photo-like renders' if args.photo else 'Front normal maps'} of the garments' own "
                     f"geometry images; CD x1e-3, F1 at 0.01, HD and BCD normalised by the reference; whole "
                     f"(diffgi.wholeness): one piece, at most 2% of the area outside it, 3% of the edges folded, "
                     f"5% layered and a face-area spread of 1.5.")
        else:
            table, rows = evaluate_label(args.folder, args.data, args.split, args.per_class, args.seed, args.steps,
                                         args.guidance, args.samples, args.tries, by_pattern=args.by_pattern)
            text = markdown(table, LABEL_COLUMNS, "Class")
            text += (f"\n\nEach sample against its nearest {args.split} garment (least CD); CD x1e-3, F1 at 0.01, "
                     f"HD and BCD normalised by that garment; whole (diffgi.wholeness): one piece, at most 2% of the "
                     f"area outside it, 3% of the edges folded, 5% layered and a face-area spread of 1.5.")
    except (ValueError, FileNotFoundError) as exc:
        print(f"free_eval: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    if args.out:
        write_text_atomic(args.out, text + "\n")
    if args.json:
        write_text_atomic(args.json, json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

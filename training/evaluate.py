"""Evaluate trained models with the paper's metrics, printed as Markdown tables.

    python -m training.evaluate --task recon runs/vae_small --data data/synthetic --split test
    python -m training.evaluate --task recon resources/weights/vae --data data/synthetic --limit 50 --out recon.md

``--task recon`` (Table 1): reconstruct every garment of the split with the
VAE (posterior mode, then DMS, or the tessellation for an occupancy model)
and score it against the DMS mesh of its ground-truth geometry image: CD
(x1e-3), EMD, JSD (x1e-3) and NC, averaged over garments, 100K surface samples
each unless ``--samples`` says otherwise. The model is a model folder, a
checkpoint or a run (its newest checkpoint; the EMA weights when present).

    python -m training.evaluate --task occupancy runs/gen_occupancy_small --data data/synthetic --steps 32
    python -m training.evaluate --task label runs/gen_label_small --data data/synthetic --per-class 8 --guidance 2

``--task occupancy`` and ``--task image`` (Table 5): for every garment of the
split, generate one latent (noise seeded by ``--seed`` plus the garment's
position, ``--steps`` Euler steps) from its condition (the pattern's TSDF map
/ the front normal map of its DMS mesh), decode it with the generator's VAE
(for occupancy the decoded TSDF is replaced by the condition's exact one),
extract the DMS mesh and score it against the DMS mesh of the ground-truth
geometry image: CD (x1e-3), F1, HD, BCD and the vertex count #V.
``--task label``: ``--per-class`` samples of every class, with, per class,
the mean CD (x1e-3) from each sample to its nearest garment of the split (the
training split by default) and how often that garment has the sampled class;
with ``--features`` (a local DINOv2 folder) also the FID / KID of its features
of front normal maps, samples against the split's garments.

    python -m training.evaluate --task drape runs/drape_pipeline --data data/synthetic --split test --out drape.md
    python -m training.evaluate --task drape resources/weights/drape --data data/synthetic --encoded

``--task drape``: a :class:`~diffgi.pipeline.DrapePipeline` folder drapes the
``pattern.json`` of every garment of the split (seed ``--seed`` plus the
garment's position, the pipeline's steps unless ``--steps``, welded) and is
scored against the garment's physics drape ``drape.obj``
(:mod:`training.drape_eval`): mean and 95th-percentile vertex error at the
same pattern point (cm), CD (x1e-3), HD, BCD (normalised by the physics
drape), the largest seam gap before and after welding (mm) and the latency
(ms), averaged over garments, against the targets (mean vertex error at most
1.5 cm, seam gap after welding 0). ``--encoded`` adds a row where the latent is
not sampled but the garment's own physics drape encoded by the pipeline's VAE:
the error a perfect generator would leave.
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
from diffgi.models.vae import DiffGIVAE
from diffgi.models.vae_loss import extract_meshes
from training import recon
from training.common.checkpoint import model_folder, trained_data
from training.data import BOUNDARIES, GIDataset, split_tags

# Table 1, GarmageSet, DiffGI-VAE: CD (1e-3), EMD, JSD (1e-3), NC
PAPER_RECON = {"CD (1e-3)": 0.46, "EMD": 0.16, "JSD (1e-3)": 1.24, "NC": 0.96}


def evaluate_recon(model_path: str | Path, data: str | Path, split: str = "test", limit: int = 0,
                   boundary: str | None = None, settings: recon.ScoreSettings | None = None,
                   batch: int = 4, device: str = "cpu", progress: bool = True,
                   frame: str | None = None, held_out: tuple[str, ...] = ()) -> dict[str, float]:
    """Mean Table 1 scores of a VAE on a split (also ``F1``, ``HD``, ``empty`` and ``garments``).

    ``held_out`` are held-out tags (:func:`~training.data.read_split`).

    Raises:
        FileNotFoundError: no model or dataset there.
        ValueError: an empty split, or a model folder that is not a DiffGI-VAE.
    """
    settings = settings or recon.ScoreSettings()
    folder = model_folder(model_path)
    boundary = boundary or trained_data(folder, "boundary") or "tsdf"
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary {boundary!r}: choose {' or '.join(BOUNDARIES)}")
    frame = frame or trained_data(folder, "frame") or "garment"
    vae = DiffGIVAE.from_pretrained(folder).to(device).eval()
    ds = GIDataset(data, split, boundary, limit, cache=False, frame=frame, held_out=held_out)
    if len(ds) == 0:
        raise ValueError(f"{data}: the {split!r} split has no garments")
    rows = []
    for start in tqdm(range(0, len(ds), batch), desc=f"recon {split}", unit="batch", disable=not progress):
        items = [ds[i] for i in range(start, min(len(ds), start + batch))]
        x = torch.stack([a for a, _ in items]).to(device)
        pred = recon.reconstruct(vae, x)
        rows += recon.score_batch(pred.cpu(), torch.stack([b for _, b in items]), boundary, settings)
    return {**recon.mean_scores(rows), "garments": float(len(rows))}

GEN_COLUMNS = ("CD (1e-3)", "F1", "HD", "BCD", "#V")
LABEL_COLUMNS = ("samples", "empty", "#V", "CD-NN (1e-3)", "NN same class")


def _split_families(data: Path, split: str) -> list[str]:
    """The family of every garment :func:`~training.data.read_split` lists, in its order."""
    from training.latents import DEFAULT_FAMILY

    entries = json.loads((Path(data) / "manifest.json").read_text())["garments"]
    return [e.get("family", DEFAULT_FAMILY) for e in entries
            if e.get("status") == "done" and (split == "all" or e.get("split") == split)]


def _score(pred, ref, samples: int) -> dict[str, float]:
    """Table 5 scores of one DMS mesh against a reference DMS mesh (NaN and ``empty`` for no surface)."""
    if len(pred.faces_f3) == 0:
        return {**{c: math.nan for c in GEN_COLUMNS}, "#V": 0.0, "empty": 1.0}
    s = metrics.compare_meshes(pred.verts_v3.detach().double().numpy(), pred.faces_f3.numpy(),
                               ref.verts_v3.detach().double().numpy(), ref.faces_f3.numpy(), n=samples,
                               with_emd=False).as_row()
    return {**{c: float(s[c]) for c in GEN_COLUMNS}, "empty": 0.0}


def evaluate_conditional(model_path: str | Path, data: str | Path, task: str, split: str = "test", limit: int = 0,
                         steps: int = 32, seed: int = 0, guidance: float = 1.0, samples: int = 100_000,
                         vae: Path | None = None, dino: Path | None = None, batch: int = 4, device: str = "cpu",
                         progress: bool = True) -> tuple[dict[str, float], dict[str, float]]:
    """Mean Table 5 scores of an occupancy or image generator on a split, and the ground truth's ``#V``.

    Raises:
        FileNotFoundError: no generator checkpoint, VAE or dataset there.
        ValueError: a generator of another task or resolution, or an empty split.
    """
    from training.common.generation import load_generator
    from training.latents import front_normals

    gen = load_generator(model_path, vae, dino, device)
    if gen.task != task:
        raise ValueError(f"{model_path}: a generator of the {gen.task} task, not {task}; pass --task {gen.task}")
    if gen.condition == "tsdf+placement":
        raise ValueError(f"{model_path}: a tsdf+placement generator needs the garments' patterns; export it with "
                         f"training.export_pipeline and evaluate that with --task drape")
    ds = GIDataset(data, split, "tsdf", limit, cache=False, frame=gen.info.get("frame", "garment"))
    if len(ds) == 0:
        raise ValueError(f"{data}: the {split!r} split has no garments")
    if ds.resolution != gen.info["resolution"]:
        raise ValueError(f"{data}: {ds.resolution}^2 geometry images, the generator makes {gen.info['resolution']}^2")
    rows, ref_v = [], []
    for start in tqdm(range(0, len(ds), batch), desc=f"{task} {split}", unit="batch", disable=not progress):
        ids = list(range(start, min(len(ds), start + batch)))
        ref = torch.stack([ds.reference(i) for i in ids])  # (B, 4, R, R)
        cond_b1rr = ref[:, 3:4]
        images = torch.stack([front_normals(r, gen.info["image_size"]) for r in ref]) if task == "image" else None
        cond, uncond = gen.conditions(cond_b1rr=cond_b1rr, images_b3ss=images)
        z = gen.sample(cond, uncond, [seed + i for i in ids], steps, guidance)
        x = gen.decode(z, cond_b1rr if task == "occupancy" else None).float().cpu()
        for p, r in zip(extract_meshes(x), extract_meshes(ref), strict=True):
            rows.append(_score(p, r, samples))
            ref_v.append(float(len(r.verts_v3)))
    means = {**recon.mean_scores(rows), "garments": float(len(rows))}
    truth = {**{c: math.nan for c in GEN_COLUMNS}, "#V": float(np.mean(ref_v))}
    return means, truth


def _surface_points(mesh, samples: int) -> np.ndarray:
    return metrics.sample_surface(mesh.verts_v3.detach().double().numpy(), mesh.faces_f3.numpy(), samples)


def frechet_distance(a_nd: np.ndarray, b_nd: np.ndarray) -> float:
    """Frechet distance of Gaussians fitted to two feature sets ``(N, D)`` (FID, without the x1e-3)."""
    from scipy import linalg

    mu_a, mu_b = a_nd.mean(0), b_nd.mean(0)
    ca, cb = np.atleast_2d(np.cov(a_nd, rowvar=False)), np.atleast_2d(np.cov(b_nd, rowvar=False))
    covmean = linalg.sqrtm(ca @ cb)
    return float(np.sum((mu_a - mu_b) ** 2) + np.trace(ca + cb - 2 * np.real(covmean)))


def kernel_distance(a_nd: np.ndarray, b_nd: np.ndarray) -> float:
    """Unbiased squared MMD with the cubic polynomial kernel ``(x.y / D + 1)^3`` (KID)."""
    d = a_nd.shape[1]
    kaa, kbb, kab = ((x @ y.T / d + 1) ** 3 for x, y in ((a_nd, a_nd), (b_nd, b_nd), (a_nd, b_nd)))
    m, n = len(a_nd), len(b_nd)
    return float((kaa.sum() - np.trace(kaa)) / (m * (m - 1)) + (kbb.sum() - np.trace(kbb)) / (n * (n - 1))
                 - 2 * kab.mean())


def _features(folder: Path, meshes_x: list[torch.Tensor], device: str) -> np.ndarray:
    """DINOv2 class-token features ``(N, C)`` of the front normal maps of geometry images ``(4, R, R)``."""
    from diffgi.models.conditioning import DinoEncoder
    from training.latents import front_normals

    enc = DinoEncoder.from_pretrained(folder).to(device)
    images = torch.stack([front_normals(x, enc.image_size) for x in meshes_x])  # (N, 3, S, S)
    return enc.encode(images.float() / 255.0)[:, 0].double().cpu().numpy()


def evaluate_label(model_path: str | Path, data: str | Path, split: str = "train", limit: int = 0,
                   per_class: int = 4, steps: int = 32, seed: int = 0, guidance: float = 1.0, samples: int = 100_000,
                   vae: Path | None = None, features: Path | None = None, device: str = "cpu",
                   progress: bool = True) -> tuple[list[tuple[str, dict[str, float]]], dict[str, float] | None]:
    """Per-class sample statistics of a label generator, and FID/KID of ``features`` (``None`` without).

    Each sample's nearest garment of the split is the one of least Chamfer distance, both in that
    garment's normalisation.

    Raises:
        FileNotFoundError: no generator checkpoint, VAE, dataset or feature extractor there.
        ValueError: a generator of another task, an empty split or ``per_class < 1``.
    """
    from scipy.spatial import cKDTree

    from training.common.generation import load_generator

    if per_class < 1:
        raise ValueError(f"--per-class must be at least 1, got {per_class}")
    gen = load_generator(model_path, vae, None, device)
    if gen.task != "label":
        raise ValueError(f"{model_path}: a generator of the {gen.task} task, not label; pass --task {gen.task}")
    ds = GIDataset(data, split, "tsdf", limit, cache=False, frame=gen.info.get("frame", "garment"))
    if len(ds) == 0:
        raise ValueError(f"{data}: the {split!r} split has no garments")
    families = _split_families(Path(data), split)[: len(ds)]
    refs = [extract_meshes(ds.reference(i)[None])[0] for i in range(len(ds))]
    ref_pts = [_surface_points(r, samples) for r in refs]
    ref_norm = [metrics.Normalisation.of(r.verts_v3.detach().double().numpy()) for r in refs]
    ref_trees = [cKDTree(p) for p in ref_pts]
    n_cls = gen.labels.num_classes
    labels = torch.arange(n_cls).repeat_interleave(per_class)
    seeds = [seed + i for i in range(len(labels))]
    xs, per = [], {name: [] for name in gen.labels.names}
    for start in tqdm(range(0, len(labels), 4), desc="label samples", unit="batch", disable=not progress):
        lab = labels[start:start + 4]
        cond, uncond = gen.conditions(labels=lab)
        x = gen.decode(gen.sample(cond, uncond, seeds[start:start + 4], steps, guidance)).float().cpu()
        for k, (g, mesh) in enumerate(zip(x, extract_meshes(x), strict=True)):
            name = gen.labels.name(int(lab[k]))
            if len(mesh.faces_f3) == 0:
                per[name].append({"empty": 1.0, "#V": 0.0, "CD-NN (1e-3)": math.nan, "NN same class": math.nan})
                continue
            xs.append(g)
            pts = _surface_points(mesh, samples)
            tree = cKDTree(pts)
            cds = [(np.mean(tree.query(rp)[0] ** 2) + np.mean(rt.query(pts)[0] ** 2)) / norm.scale ** 2
                   for rp, rt, norm in zip(ref_pts, ref_trees, ref_norm, strict=True)]
            j = int(np.argmin(cds))
            per[name].append({"empty": 0.0, "#V": float(len(mesh.verts_v3)), "CD-NN (1e-3)": cds[j] * 1e3,
                              "NN same class": float(families[j] == name)})
    table = []
    for name, scored in [*per.items(), ("all", [r for group in per.values() for r in group])]:
        table.append((name, {**recon.mean_scores(scored), "samples": float(len(scored))}))
    fid = None
    if features is not None:
        if len(xs) < 2:
            raise ValueError("FID/KID need at least two samples with a surface")
        a = _features(Path(features), xs, device)
        b = _features(Path(features), [ds.reference(i) for i in range(len(ds))], device)
        fid = {"FID": frechet_distance(a, b), "KID": kernel_distance(a, b)}
    return table, fid


def _main_generator(args: argparse.Namespace) -> str:
    """The table of a generator task."""
    split = args.split or ("train" if args.task == "label" else "test")
    if args.task == "label":
        table, fid = evaluate_label(args.model, args.data, split, args.limit, args.per_class, args.steps, args.seed,
                                    args.guidance, args.samples, args.vae, args.features, args.device)
        text = recon.markdown_table(table, LABEL_COLUMNS, first="Class")
        text += (f"\n\nCD-NN: Chamfer distance (x1e-3) from each sample to its nearest {split} garment; "
                 f"{args.steps} steps, guidance {args.guidance}.")
        if fid is None:
            text += ("\n\nP-FID/P-KID skipped: pass --features PATH (a local DINOv2 folder, whose features of front "
                     "normal maps stand in for a point-cloud extractor) to compute them.")
        else:
            text += (f"\n\nFID {fid['FID']:.4f}, KID {fid['KID']:.6f} ({args.features} features of front normal "
                     f"maps, samples against the {split} garments).")
        return text
    means, truth = evaluate_conditional(args.model, args.data, args.task, split, args.limit, args.steps, args.seed,
                                        args.guidance, args.samples, args.vae, args.dino, device=args.device)
    text = recon.markdown_table([(f"{args.model} ({split}, {int(means['garments'])} garments, {args.steps} steps)",
                                  means), ("ground truth (DMS of the geometry image)", truth)], GEN_COLUMNS)
    if means["empty"] > 0:
        text += f"\n\n{means['empty']:.0%} of the generated garments had no surface and are left out of the means."
    return text


def _main_drape(args: argparse.Namespace) -> int:
    """``--task drape``: print (and with ``--out`` write) the table; returns the exit code."""
    from training import drape_eval

    split = args.split or "test"
    try:
        if args.steps is not None and args.steps < 1:
            raise ValueError(f"--steps must be at least 1, got {args.steps}")
        if args.ensemble is not None and args.ensemble < 1:
            raise ValueError(f"--ensemble must be at least 1, got {args.ensemble}")
        if args.relax is not None and args.relax < 0:
            raise ValueError(f"--relax must be >= 0 steps, got {args.relax}")
        if args.relax_rounds is not None and args.relax_rounds < 1:
            raise ValueError(f"--relax-rounds must be at least 1, got {args.relax_rounds}")
        tags, families = split_tags(args.held_out), []
        means, per_garment = drape_eval.evaluate_drape(args.model, args.data, split, args.limit, args.seed,
                                                       args.steps, args.samples, ensemble=args.ensemble,
                                                       relax=args.relax, relax_rounds=args.relax_rounds,
                                                       mesh_resolution=args.mesh_resolution,
                                                       preview_decode=args.preview_decode, student=args.student,
                                                       tags=tags, families=families,
                                                       own_body=not args.default_body)
        ceiling = (drape_eval.evaluate_drape(args.model, args.data, split, args.limit, args.seed, args.steps,
                                             args.samples, encoded=True, relax=args.relax, tags=tags,
                                             own_body=not args.default_body)[0]
                   if args.encoded else None)
    except (ValueError, FileNotFoundError) as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    steps = ("the student (one evaluation)" if args.student
             else f"{args.steps} steps" if args.steps else "the pipeline's steps")
    if args.ensemble:
        steps += f", mean of {args.ensemble} samples"
    if args.relax is not None:
        steps += f", {args.relax} relax steps"
    if args.relax_rounds is not None:
        steps += f" in {args.relax_rounds} rounds"
    if args.mesh_resolution:
        steps += f", mesh at {args.mesh_resolution} px"
    if args.preview_decode:
        steps += ", the preview decoder"
    target = {c: drape_eval.TARGETS.get(c, math.nan) for c in drape_eval.COLUMNS}
    rows = [(f"{args.model} ({split}, {int(means['garments'])} garments, {steps})", means)]
    if len(set(families)) > 1:
        rows += [(f"  {family} ({int(m['garments'])})", m) for family, m in drape_eval.by_family(per_garment, families)]
    if ceiling is not None:
        rows.append(("the physics drape encoded and decoded (the VAE's share)", ceiling))
    table = recon.markdown_table(rows + [("target (at most)", target)], drape_eval.COLUMNS)
    met = [f"{c} {means[c]:.3f} {'<=' if means[c] <= t else '>'} {t:g}: {'met' if means[c] <= t else 'NOT met'}"
           for c, t in drape_eval.TARGETS.items()]
    table += ("\n\nVertex error: distance from each learned vertex to the physics drape at the same pattern point. "
              "CD, HD, BCD in the physics drape's normalisation; seam gaps are the largest over a garment's seams; "
              "plausible: the share of drapes whose plausibility report finds no problem"
              + (" (pushed out of and judged against the default mannequin). " if args.default_body else
                 " (each pushed out of and judged against the mannequin of the body it was draped on). ") +
              "Targets: " + "; ".join(met) + ".")
    print(table)
    if args.out:
        write_text_atomic(args.out, table + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=["recon", "label", "image", "occupancy", "drape"], required=True)
    parser.add_argument("model", type=Path, help="a model folder, checkpoint or run (drape: a pipeline folder)")
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (with manifest.json)")
    parser.add_argument("--split", choices=["train", "val", "test", "all", "held_out"],
                        help="default: test (train for --task label, the garments samples are compared with)")
    parser.add_argument("--held-out", default="", metavar="TAGS",
                        help="comma-separated tags (families, parts) held out of training: their garments leave "
                             "train, val and test and make the held_out split")
    parser.add_argument("--limit", type=int, default=0, help="at most this many garments (0: all)")
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per mesh")
    parser.add_argument("--boundary", choices=BOUNDARIES, help="override the boundary the model was trained with")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--out", type=Path, help="also write the table to this Markdown file")
    gen = parser.add_argument_group("generators (--task label, image, occupancy, drape)")
    gen.add_argument("--steps", type=int, help="Euler steps of the flow ODE (default 32; drape: the pipeline's)")
    gen.add_argument("--seed", type=int, default=0, help="noise seed of the first sample")
    gen.add_argument("--guidance", type=float, default=1.0, help="classifier-free guidance (label, image)")
    gen.add_argument("--per-class", type=int, default=4, help="samples per class (label)")
    gen.add_argument("--features", type=Path, help="a local DINOv2 folder: FID/KID of the label samples")
    gen.add_argument("--encoded", action="store_true",
                     help="drape: also score the physics drapes encoded and decoded by the pipeline (no sampling)")
    gen.add_argument("--ensemble", type=int, help="drape: samples averaged per garment (default the pipeline's)")
    gen.add_argument("--relax", type=int, help="drape: steps of isometric relax (default the pipeline's; 0 none)")
    gen.add_argument("--relax-rounds", type=int, help="drape: rounds the relax steps run in, each followed by the "
                                                      "push-out (default the pipeline's)")
    gen.add_argument("--mesh-resolution", type=int,
                     help="drape: extract the mesh at this coarser resolution, as the app's preview does (e.g. 128)")
    gen.add_argument("--preview-decode", action="store_true",
                     help="drape: decode by the pipeline's preview decoder, meshed at its resolution (as the preview)")
    gen.add_argument("--student", action="store_true",
                     help="drape: the latent from the pipeline's student in one evaluation (no sampling)")
    gen.add_argument("--default-body", action="store_true",
                     help="drape: push out of and judge against the default mannequin, not each garment's own body")
    gen.add_argument("--vae", type=Path, help="the VAE folder, if not where the generator's checkpoint says")
    gen.add_argument("--dino", type=Path, help="the DINOv2 folder, if not where the generator's checkpoint says")
    args = parser.parse_args(argv)
    if args.task == "drape":
        return _main_drape(args)
    args.steps = args.steps or 32
    if args.task != "recon":
        try:
            table = _main_generator(args)
        except (ValueError, FileNotFoundError) as exc:
            print(f"evaluate: error: {exc}", file=sys.stderr)
            return 2
        print(table)
        if args.out:
            write_text_atomic(args.out, table + "\n")
        return 0
    args.split = args.split or "test"
    try:
        means = evaluate_recon(args.model, args.data, args.split, args.limit, args.boundary,
                               recon.ScoreSettings(samples=args.samples), device=args.device,
                               held_out=split_tags(args.held_out))
    except (ValueError, FileNotFoundError) as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    table = recon.markdown_table([(f"{args.model} ({args.split}, {int(means['garments'])} garments)", means),
                                  ("paper, GarmageSet (Table 1)", PAPER_RECON)])
    if means["empty"] > 0:
        table += f"\n\n{means['empty']:.0%} of the reconstructions had no surface and are left out of the means."
    print(table)
    if args.out:
        write_text_atomic(args.out, table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Evaluate trained models with the paper's metrics, printed as Markdown tables.

    python -m training.evaluate --task recon runs/vae_small --data data/synthetic --split test
    python -m training.evaluate --task recon resources/weights/vae --data data/synthetic --limit 50 --out recon.md

``--task recon`` (Table 1): reconstruct every garment of the split with the
VAE (posterior mode, then DMS, or the tessellation for an occupancy model)
and score it against the DMS mesh of its ground-truth geometry image: CD
(x1e-3), EMD, JSD (x1e-3) and NC, averaged over garments, 100K surface samples
each unless ``--samples`` says otherwise. The model is a model folder, a
checkpoint or a run (its newest checkpoint; the EMA weights when present).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from tqdm import tqdm

from diffgi.atomic import write_text_atomic
from diffgi.models.vae import DiffGIVAE
from training import recon
from training.common.checkpoint import model_folder
from training.data import BOUNDARIES, GIDataset

# Table 1, GarmageSet, DiffGI-VAE: CD (1e-3), EMD, JSD (1e-3), NC
PAPER_RECON = {"CD (1e-3)": 0.46, "EMD": 0.16, "JSD (1e-3)": 1.24, "NC": 0.96}


def trained_data(folder: Path, key: str) -> str | None:
    """A ``data`` setting (``boundary``, ``frame``) a model folder was trained with, from its checkpoint or run."""
    for candidate in (folder.parent / "state.json", folder.parent.parent.parent / "config.json",
                      folder / "training.json"):
        if candidate.is_file():
            cfg = json.loads(candidate.read_text())
            cfg = cfg.get("config", cfg)
            if isinstance(cfg.get("data"), dict) and key in cfg["data"]:
                return cfg["data"][key]
    return None


def evaluate_recon(model_path: str | Path, data: str | Path, split: str = "test", limit: int = 0,
                   boundary: str | None = None, settings: recon.ScoreSettings | None = None,
                   batch: int = 4, device: str = "cpu", progress: bool = True,
                   frame: str | None = None) -> dict[str, float]:
    """Mean Table 1 scores of a VAE on a split (also ``F1``, ``HD``, ``empty`` and ``garments``).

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
    ds = GIDataset(data, split, boundary, limit, cache=False, frame=frame)
    if len(ds) == 0:
        raise ValueError(f"{data}: the {split!r} split has no garments")
    rows = []
    for start in tqdm(range(0, len(ds), batch), desc=f"recon {split}", unit="batch", disable=not progress):
        items = [ds[i] for i in range(start, min(len(ds), start + batch))]
        x = torch.stack([a for a, _ in items]).to(device)
        pred = recon.reconstruct(vae, x)
        rows += recon.score_batch(pred.cpu(), torch.stack([b for _, b in items]), boundary, settings)
    return {**recon.mean_scores(rows), "garments": float(len(rows))}


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=["recon"], required=True)
    parser.add_argument("model", type=Path, help="a model folder, checkpoint or run")
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (with manifest.json)")
    parser.add_argument("--split", default="test", choices=["train", "val", "test", "all"])
    parser.add_argument("--limit", type=int, default=0, help="at most this many garments (0: all)")
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per mesh")
    parser.add_argument("--boundary", choices=BOUNDARIES, help="override the boundary the model was trained with")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--out", type=Path, help="also write the table to this Markdown file")
    args = parser.parse_args(argv)
    try:
        means = evaluate_recon(args.model, args.data, args.split, args.limit, args.boundary,
                               recon.ScoreSettings(samples=args.samples), device=args.device)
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

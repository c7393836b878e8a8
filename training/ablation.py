"""The VAE ablation (the paper's Table 2): Occ/TSDF x with/without the normal loss, same data, steps and seed.

    python -m training.ablation --config training/configs/vae_small.toml --out runs/ablation train.steps=5000
    python -m training.ablation --config training/configs/vae_tiny.toml --out /tmp/abl data.root=DATA --split val

Each variant trains with :mod:`training.train_vae` into ``OUT/<variant>/``
(resuming if it was interrupted; a finished variant is not trained again),
then is scored on ``--split`` with :func:`training.evaluate.evaluate_recon`.
The table, with the paper's GarmageSet numbers beside it, is printed and
written to ``OUT/ablation.md``.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

from diffgi.atomic import write_text_atomic
from training import recon, train_vae
from training.common.config import load_config
from training.evaluate import evaluate_recon

# name: (data.boundary, normal loss on)
VARIANTS = {"occ": ("occupancy", False), "occ+normal": ("occupancy", True), "tsdf": ("tsdf", False),
            "tsdf+normal": ("tsdf", True)}
# Table 2: CD (1e-3), EMD, JSD (1e-3), NC on GarmageSet
PAPER = {"occ": (1.503, 0.171, 4.539, 0.906), "occ+normal": (1.313, 0.166, 4.257, 0.947),
         "tsdf": (0.595, 0.165, 2.169, 0.921), "tsdf+normal": (0.461, 0.160, 1.244, 0.961)}


def variant_config(cfg: dict, name: str, out: Path) -> dict:
    """The training config of one variant: the shared one with its boundary, normal weight and folder."""
    boundary, normal = VARIANTS[name]
    v = copy.deepcopy(cfg)
    v["data"]["boundary"] = boundary
    if not normal:
        v["loss"]["l_normal"] = 0.0
    elif v["loss"]["l_normal"] <= 0:
        raise ValueError("the +normal variants need loss.l_normal > 0")
    v["run"]["out"] = str(out / name)
    return v


def run(cfg: dict, out: Path, split: str = "test", limit: int = 0, samples: int = 100_000,
        variants: tuple[str, ...] = tuple(VARIANTS)) -> tuple[str, dict[str, dict[str, float]]]:
    """Train and score the variants; returns the Markdown table and the means per variant."""
    results = {}
    for name in variants:
        print(f"ablation: {name}", file=sys.stderr)
        vcfg = variant_config(cfg, name, out)
        last = train_vae.train(vcfg, resume=True)
        results[name] = evaluate_recon(last, vcfg["data"]["root"], split, limit, vcfg["data"]["boundary"],
                                       recon.ScoreSettings(samples=samples), progress=False)
    steps = cfg["train"]["steps"]
    rows = [(f"{name} ({steps} steps)", results[name]) for name in variants]
    rows += [(f"paper: {name}", dict(zip(recon.COLUMNS, PAPER[name], strict=True))) for name in variants]
    table = recon.markdown_table(rows, first="Variant")
    n = int(next(iter(results.values()))["garments"])
    table += (f"\n\nSame data ({cfg['data']['root']}, {split} split, {n} garments), {steps} steps and seed "
              f"{cfg['run']['seed']} for every variant; the paper's rows are GarmageSet.")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "ablation.md", table + "\n")
    return table, results


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="ablation", description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, help="the shared training config (TOML)")
    parser.add_argument("--out", type=Path, required=True, help="folder of the four runs and the table")
    parser.add_argument("--split", default="test", choices=["train", "val", "test", "all"])
    parser.add_argument("--limit", type=int, default=0, help="score at most this many garments (0: all)")
    parser.add_argument("--samples", type=int, default=100_000, help="surface samples per mesh")
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated subset of {list(VARIANTS)}")
    parser.add_argument("overrides", nargs="*", metavar="section.key=value")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(train_vae.DEFAULTS, args.config, args.overrides)
        names = tuple(v.strip() for v in args.variants.split(",") if v.strip())
        unknown = [v for v in names if v not in VARIANTS]
        if unknown or not names:
            raise ValueError(f"--variants: unknown {unknown}; choose from {', '.join(VARIANTS)}")
        table, _ = run(cfg, args.out, args.split, args.limit, args.samples, names)
    except (ValueError, FileNotFoundError, FloatingPointError) as exc:
        print(f"ablation: error: {exc}", file=sys.stderr)
        return 2
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())

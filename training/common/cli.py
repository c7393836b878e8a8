"""The command line every training script shares: ``--config``, ``--resume``, ``--print-config``, overrides."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path


def training_parser(prog: str, description: str, configs: str) -> argparse.ArgumentParser:
    """A parser with the shared options; ``configs`` names the config files, e.g. ``vae_*.toml``."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--config", type=Path, help=f"a TOML file (training/configs/{configs})")
    parser.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in run.out")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    parser.add_argument("overrides", nargs="*", metavar="section.key=value")
    return parser


def run_training(prog: str, args: argparse.Namespace, resolve: Callable[[], dict],
                 train: Callable[[dict, bool], Path | None]) -> int:
    """Resolve the config, train, and turn bad input into one line on stderr and exit code 2."""
    try:
        cfg = resolve()
        if args.print_config:
            print(json.dumps(cfg, indent=1))
            return 0
        last = train(cfg, args.resume)
    except (ValueError, FileNotFoundError, FloatingPointError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{prog}: last checkpoint {last}")
    return 0

#!/usr/bin/env bash
# Build the wheel and sdist of diffgi into dist/.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install -q build
python -m build --outdir dist .

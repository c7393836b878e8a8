"""Shared fixtures. ``tests/`` is on ``sys.path`` so tests can import ``helpers``."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers import FIXTURES, REPO  # noqa: E402, F401

from diffgi.shapes import skirt_mesh  # noqa: E402


@pytest.fixture(scope="session")
def skirt():
    """A two-panel skirt with folds and a cut-out (~2K faces)."""
    return skirt_mesh()


@pytest.fixture(scope="session")
def garmentcode_dir() -> Path:
    """The GarmentCode fixtures folder; the test is skipped when it is absent."""
    folder = FIXTURES / "garmentcode"
    if not folder.is_dir():
        pytest.skip(f"GarmentCode fixtures not found at {folder}")
    return folder

"""Shared fixtures. ``tests/`` is on ``sys.path`` so tests can import ``helpers``."""

from __future__ import annotations

import atexit
import gc
import os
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



_SESSION_DONE = []


def _quiet_teardown() -> None:
    """After the session and every other atexit handler: standard error to /dev/null for the interpreter's own
    teardown (see :func:`pytest_unconfigure`)."""
    if _SESSION_DONE:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(os.open(os.devnull, os.O_WRONLY), 2)


atexit.register(_quiet_teardown)  # registered before the libraries' handlers, so it runs after them


def pytest_unconfigure(config):
    """Keep pytest's summary the last line of the run.

    OpenImageIO and manifold3d (nanobind bindings) print "nanobind: leaked N instances!" and a list of their
    module-level objects when the interpreter tears their modules down after the session, which says nothing
    about the tests. Garbage is collected here (so real cycles are released) and the interpreter's teardown
    that follows writes nothing to standard error.
    """
    for name in ("last_type", "last_value", "last_traceback", "last_exc"):
        if hasattr(sys, name):
            setattr(sys, name, None)
    gc.collect()
    _SESSION_DONE.append(True)

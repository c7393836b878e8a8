"""Shared fixtures. ``tests/`` is on ``sys.path`` so tests can import ``helpers``."""

from __future__ import annotations

import atexit
import gc
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers import FIXTURES, REPO  # noqa: E402, F401

from diffgi.shapes import skirt_mesh  # noqa: E402

# Pipelines loaded from folders run on torch in the tests, as the tiny pipelines built in memory do (a loaded one
# would otherwise export every random-weight network to ONNX); tests/diffgi/test_runtime.py asks for ONNX itself.
os.environ.setdefault("DIFFGI_RUNTIME", "torch")
# Exported networks and deformed bodies are cached in a folder of this run, not the user's: made by the first process
# (the controller of a parallel run, whose environment its workers inherit) and removed when it ends.
_OWN_CACHE = "DIFFGI_CACHE" not in os.environ
if _OWN_CACHE:
    os.environ["DIFFGI_CACHE"] = tempfile.mkdtemp(prefix="diffgi-tests-cache-")

_WORKER = os.environ.get("PYTEST_XDIST_WORKER")  # set in the processes of a parallel run (pytest -n N)
if _WORKER:
    import torch

    torch.set_num_threads(1)  # N workers share the cores; two intra-op threads each would stall one another


# The longest test files (seconds on 2 cores, serially): in a parallel run they start first, so that no long file
# is handed out last while the other worker has nothing left to do. Order only; any file may be missing or added.
LONGEST_FIRST = (
    "diffgi/garment/designs/test_design_families.py",  # 360 s: a physics drape of every family
    "app/ui/test_main_window.py",  # 140 s
    "training/test_drape_spread.py",  # 110 s
    "training/test_make_dataset.py",  # 108 s
    "diffgi/garment/test_drape.py",  # 98 s
    "app/test_main_cli.py",  # 96 s
    "test_packaging.py",  # 67 s
    "diffgi/test_runtime.py",  # about 70 s: ONNX exports of the tiny networks and of the shipped ones
    "training/test_drape_eval.py",  # 60 s
    "diffgi/test_pipeline.py",  # 58 s
    "training/test_train_vae.py",  # 53 s
    "app/ui/test_arrange.py",  # 52 s
    "training/test_train_generator.py",  # 43 s
    "training/test_drape_store.py",  # 36 s
)


def pytest_collection_modifyitems(config, items):
    """In a parallel run: exclusive tests first (they then wait for the least), then the longest files; else the
    collected order (a serial run keeps it all)."""
    if not _WORKER:
        return
    here = Path(__file__).resolve().parent
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}

    def key(item):
        path = Path(str(item.fspath)).resolve()
        name = path.relative_to(here).as_posix() if path.is_relative_to(here) else path.as_posix()
        return (item.get_closest_marker("exclusive") is None, rank.get(name, len(rank)))

    items[:] = sorted(items, key=key)  # stable: within a file, and among the rest, the collected order


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """In a parallel run, a test marked ``exclusive`` (it measures how the app keeps up) runs with no other test
    beside it: it takes the run's lock alone, every other test takes it shared, each for its whole run (setup with
    the module and session fixtures it starts, call, teardown)."""
    if not _WORKER:
        yield
        return
    import fcntl
    import tempfile

    alone = item.get_closest_marker("exclusive") is not None
    run = item.config.workerinput["testrunuid"]  # one id for all the workers of a run
    with open(Path(tempfile.gettempdir()) / f"diffgi-tests-{run}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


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
    if _OWN_CACHE and not _WORKER:  # the run's cache folder (a worker's is its controller's, removed there)
        shutil.rmtree(os.environ["DIFFGI_CACHE"], ignore_errors=True)
    _SESSION_DONE.append(True)

"""``diffgi-studio FILE --screenshot PNG --quit``: opens the file, drapes, saves a picture of the window, exits."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from helpers import REPO, tiny_drape_pipeline  # noqa: E402
from PIL import Image  # noqa: E402

from app.ui.colours import panel_rgb  # noqa: E402


def _run(*args, tmp_path, **env_vars):
    env = {**os.environ, "DIFFGI_STUDIO_HOME": str(tmp_path / "home"), **env_vars}
    return subprocess.run([sys.executable, "-m", "app.main", *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("native_view", ["1", "0"])
def test_screenshot_of_a_draped_pattern(tmp_path, native_view):
    """The 3D view in a native child window (the default) and in the window's own surface."""
    weights = tmp_path / "pipe"
    tiny_drape_pipeline().save_pretrained(weights)
    png = tmp_path / "shot.png"
    r = _run(REPO / "resources" / "examples" / "patterns" / "skirt.json", "--weights", weights, "--screenshot", png,
             "--quit", tmp_path=tmp_path, DIFFGI_STUDIO_NATIVE_VIEW=native_view)
    assert r.returncode == 0, r.stderr
    assert "QOpenGLWidget" not in r.stderr
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape[0] > 400 and img.shape[1] > 800
    assert img.reshape(-1, 3).std(axis=0).min() > 20  # not blank
    # the panel colours of the canvas are in the picture
    for k in range(2):
        near = np.abs(img - np.asarray(panel_rgb(k))).sum(axis=2) < 30
        assert near.sum() > 200, k
    # and so is the 3D view: the shaded garment's coloured pixels on the right (background and mannequin are grey)
    right = img[:, int(img.shape[1] * 0.65):]
    assert ((right.max(axis=2) - right.min(axis=2)) > 80).sum() > 2000


def test_bad_files_exit_2_with_one_line(tmp_path):
    r = _run(tmp_path / "missing.dgs", "--quit", tmp_path=tmp_path)
    assert r.returncode == 2 and "no such file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "bad.json"
    bad.write_text('{"something": 1}')
    r = _run(bad, "--quit", tmp_path=tmp_path)
    assert r.returncode == 2 and "bad.json" in r.stderr


def test_self_test_drapes_the_example_without_a_window(tmp_path):
    weights = tmp_path / "pipe"
    tiny_drape_pipeline().save_pretrained(weights)
    r = _run("--self-test", "--weights", weights, tmp_path=tmp_path)
    assert r.returncode == 0 and "self-test passed" in r.stdout, r.stderr
    r = _run("--self-test", "--weights", tmp_path / "nothing", tmp_path=tmp_path)
    assert r.returncode == 1 and "self-test failed" in r.stderr

"""The first DiffGI Studio window, under a real X server (pytest-xvfb)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("PySide6")

from PySide6.QtGui import QImage  # noqa: E402
from PySide6.QtWidgets import QMessageBox  # noqa: E402

from app.ui.gi_view import GIWindow  # noqa: E402
from diffgi.convert import mesh_to_gi  # noqa: E402
from diffgi.obj_io import write_obj  # noqa: E402


def test_opening_a_geometry_image_shows_it(qtbot, tmp_path, skirt):
    path = tmp_path / "skirt.exr"
    mesh_to_gi(skirt, resolution=64).save(path)
    window = GIWindow()
    qtbot.addWidget(window)
    window.show()
    with qtbot.waitSignal(window.loaded, timeout=10_000) as blocker:
        assert window.open_path(path)
    assert blocker.args == ["skirt.exr"]
    pix = window.image_label.pixmap()
    assert not pix.isNull() and pix.width() > pix.height()
    assert "2 charts (front, back)" in window.statusBar().currentMessage()


def test_opening_a_mesh_converts_it(qtbot, tmp_path, skirt):
    path = tmp_path / "skirt.obj"
    write_obj(path, skirt)
    window = GIWindow()
    qtbot.addWidget(window)
    with qtbot.waitSignal(window.loaded, timeout=20_000):
        assert window.open_path(path)
    assert window.gi is not None and window.gi.resolution == 256


def test_a_corrupt_file_shows_an_error_and_changes_nothing(qtbot, tmp_path, skirt, monkeypatch):
    good = tmp_path / "skirt.exr"
    mesh_to_gi(skirt, resolution=64).save(good)
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"not an image")
    shown = []
    monkeypatch.setattr(QMessageBox, "critical", lambda parent, title, text: shown.append(text))
    window = GIWindow()
    qtbot.addWidget(window)
    window.open_path(good)
    before = window.gi
    assert not window.open_path(bad)
    assert window.gi is before and len(shown) == 1 and "bad.exr" in shown[0]


def test_screenshot_command_writes_a_picture(tmp_path, skirt):
    src = tmp_path / "skirt.obj"
    write_obj(src, skirt)
    shot = tmp_path / "shot.png"
    proc = subprocess.run(
        [sys.executable, "-m", "app.main", str(src), "--screenshot", str(shot), "--quit"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    image = QImage(str(shot))
    assert image.width() >= 800
    arr = np.frombuffer(image.convertToFormat(QImage.Format.Format_RGB888).constBits(), np.uint8)
    assert arr.std() > 20  # not blank


def test_screenshot_command_rejects_a_bad_file(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "app.main", str(tmp_path / "missing.obj"), "--quit"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and "missing.obj" in proc.stderr

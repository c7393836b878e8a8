"""Fixtures of the window tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def window(qtbot, tmp_path, monkeypatch):
    """A studio window draping with a tiny random pipeline on a worker thread (a test module's own ``window``
    fixture takes precedence)."""
    pytest.importorskip("PySide6")
    pytest.importorskip("pyvistaqt")
    from helpers import studio_window, tiny_drape_pipeline

    pipe = tiny_drape_pipeline()
    w = studio_window(qtbot, tmp_path, monkeypatch, lambda: pipe, isolate=False)
    yield w
    w.close()

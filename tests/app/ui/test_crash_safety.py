"""A crash in the middle of a save leaves the previous file intact, and the autosave brings the work back."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from helpers import REPO  # noqa: E402

from app.model.files import recover, recoverable  # noqa: E402
from app.model.project import from_template, load_project, save_project  # noqa: E402

CHILD = textwrap.dedent("""
    import pathlib, sys, time
    from PySide6.QtWidgets import QApplication
    from app.model import edits
    from app.ui.main_window import StudioWindow

    app = QApplication([])
    w = StudioWindow(lambda: None, isolate=False)
    w.auto_drape = False  # no drapes in this process
    w.open_path(sys.argv[1])
    w.commit(edits.move_panel(w.project, "back", 12.0, 0.0), "Move back")
    print("autosave", w.autosave(), flush=True)

    real = pathlib.Path.write_text
    def slow_write(self, text, *args, **kwargs):  # half the file, then hang: the kill comes now
        with open(self, "w", encoding="utf-8") as f:
            f.write(text[: len(text) // 2])
            f.flush()
        print("writing", self, flush=True)
        time.sleep(60)
        return real(self, text, *args, **kwargs)
    pathlib.Path.write_text = slow_write
    w.save_as(sys.argv[1])
""")


def test_kill_mid_save_keeps_the_previous_file_and_the_autosave_recovers(tmp_path):
    path = tmp_path / "tee.dgs"
    before = from_template("tee")
    save_project(path, before)
    env = {**os.environ, "DIFFGI_STUDIO_HOME": str(tmp_path / "home"), "DIFFGI_STUDIO_NO_PROMPTS": "1"}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                             text=True)
    try:
        lines = []
        for line in child.stdout:
            lines.append(line.strip())
            if line.startswith("writing"):
                child.kill()  # mid-save: half of the new file is on disk beside the old one
                break
        child.wait(30)
    finally:
        if child.poll() is None:
            child.kill()
    assert any(x.startswith("writing") for x in lines), lines
    assert load_project(path) == before  # the previous file, intact
    leftovers = [p for p in tmp_path.iterdir() if p.name not in ("tee.dgs", "home")]
    assert all(p.name.startswith(".") for p in leftovers)  # only the hidden temporary file of the broken save
    os.environ["DIFFGI_STUDIO_HOME"] = str(tmp_path / "home")
    try:
        found = recoverable()
        assert len(found) == 1
        project, source, _ = recover(found[0])
    finally:
        del os.environ["DIFFGI_STUDIO_HOME"]
    assert source == str(path)
    assert project.offsets["back"][0] == before.offsets["back"][0] + 12.0  # the unsaved edit is back

"""Crash recovery in the window: Save removes the session's autosave; every crashed session's autosave is offered,
newest first; one that cannot be read, whatever it holds, is shown, quarantined and never offered again; the app
offers recovery from its event loop, once the window is up."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from PySide6.QtCore import QThread, QTimer  # noqa: E402
from PySide6.QtWidgets import QApplication, QMessageBox  # noqa: E402

from app.model import edits, files  # noqa: E402
from app.model.project import from_template, project_to_dict  # noqa: E402
from app.ui.main_window import StudioWindow  # noqa: E402

Yes, No, Cancel = QMessageBox.StandardButton.Yes, QMessageBox.StandardButton.No, QMessageBox.StandardButton.Cancel


def dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait(30)
    return p.pid


def orphan(project, written: float, source: str | None = None) -> Path:
    """The autosave of a crashed session, last written at ``written``."""
    path = files.write_autosave(project, source, path=files.autosave_path(dead_pid()))
    os.utime(path, (written, written))
    return path


@pytest.fixture
def dialogs(tmp_path, monkeypatch):
    """The app's home in ``tmp_path``; message boxes recorded, questions answered from ``dialogs.answers``."""

    class Dialogs:
        errors: list[str] = []
        questions: list[str] = []
        answers: list[QMessageBox.StandardButton] = []

    d = Dialogs()
    d.errors, d.questions, d.answers = [], [], []
    monkeypatch.setenv("DIFFGI_STUDIO_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("DIFFGI_STUDIO_NO_PROMPTS", "1")
    monkeypatch.setattr(QMessageBox, "critical", lambda parent, title, text, *a, **k: d.errors.append(text))

    def question(parent, title, text, *a, **k):
        d.questions.append(text)
        return d.answers.pop(0)

    monkeypatch.setattr(QMessageBox, "question", question)
    return d


@pytest.fixture
def window(qtbot, dialogs):
    w = StudioWindow(lambda: None, isolate=False)
    w.auto_drape = False  # no drapes: these tests are about files
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.close()


def test_save_removes_the_sessions_autosave(window, tmp_path):
    window.set_project(from_template("tee"))
    window.commit(edits.move_panel(window.project, "back", 5.0, 0.0), "Move back")
    autosave = window.autosave()
    assert autosave == files.autosave_path() and autosave.exists()
    assert window.save_as(tmp_path / "tee.dgs")
    assert not autosave.exists()  # a crash now offers nothing older than the saved file
    assert window.autosave() is None  # nothing changed since the save
    window.commit(edits.move_panel(window.project, "back", 1.0, 0.0), "Move back")
    assert window.autosave() == autosave and autosave.exists()  # the next change is autosaved again


def test_every_orphan_is_offered_newest_first_declined_ones_go_the_rest_wait(window, dialogs):
    now = time.time()
    moved = edits.move_panel(from_template("tee"), "back", 12.0, 0.0)
    oldest = orphan(from_template("skirt"), now - 300)
    middle = orphan(moved, now - 200, source="/work/tee.dgs")
    newest = orphan(from_template("tee"), now - 100)
    dialogs.answers[:] = [No, Yes]
    assert window.offer_recovery() == 1
    assert len(dialogs.questions) == 2 and "1 of 3" in dialogs.questions[0] and "2 of 3" in dialogs.questions[1]
    assert "an unsaved project" in dialogs.questions[0] and "tee.dgs" in dialogs.questions[1]
    assert not newest.exists()  # declined: removed after asking
    assert not middle.exists() and window.project == moved and window.path == Path("/work/tee.dgs")
    assert not window.undo.isClean()  # unsaved changes to the file it came from
    saved = json.loads(files.autosave_path().read_text())  # the work is in this session's autosave now
    assert {k: saved[k] for k in project_to_dict(moved)} == project_to_dict(moved)
    assert files.recoverable() == [oldest]  # the older one waits for the next start
    dialogs.answers[:] = [Cancel]  # the next start: asked again, kept again
    assert window.offer_recovery() == 0 and len(dialogs.questions) == 3 and oldest.exists()
    assert dialogs.errors == []


CORRUPT = {
    "garbage bytes": b"\x00\x01\xfe\xff garbage \x89PNG",
    "valid JSON, wrong types": json.dumps({"format": "diffgi-studio-project", "version": 1, "pattern": [1, 2],
                                           "offsets": "here", "seed": "seven"}).encode(),
    "a huge number": json.dumps(project_to_dict(from_template("tee"))).replace('"seed": 0', '"seed": 1e999').encode(),
    "wrong autosave info": json.dumps({**project_to_dict(from_template("tee")), "autosave": {"time": "soon"}}).encode(),
    "nested too deeply": b"[" * 100_000 + b"]" * 100_000,
}


@pytest.mark.parametrize("kind", list(CORRUPT))
def test_a_corrupt_autosave_at_start_is_shown_quarantined_and_never_offered_again(window, dialogs, kind):
    now = time.time()
    good = orphan(from_template("skirt"), now - 100)
    bad = orphan(from_template("tee"), now)
    bad.write_bytes(CORRUPT[kind])
    dialogs.answers[:] = [Cancel]
    assert window.offer_recovery() == 0  # no exception: the window runs on
    assert len(dialogs.errors) == 1 and bad.name in dialogs.errors[0] and "quarantine" in dialogs.errors[0]
    assert not bad.exists()
    assert (files.autosave_dir() / "quarantine" / bad.name).read_bytes() == CORRUPT[kind]
    assert len(dialogs.questions) == 1 and " of " not in dialogs.questions[0]  # the good one alone is offered
    assert window.project.pattern.name == "untitled"  # nothing changed
    dialogs.answers[:] = [Cancel]  # the next start
    assert window.offer_recovery() == 0
    assert len(dialogs.errors) == 1 and len(dialogs.questions) == 2
    assert files.recoverable() == [good]


@pytest.mark.parametrize("error", [RecursionError("maximum recursion depth exceeded"), MemoryError(),
                                   FileNotFoundError(2, "No such file or directory"), KeyError("pattern")])
def test_any_error_reading_an_autosave_at_start_is_shown_and_the_file_quarantined(window, dialogs, monkeypatch,
                                                                                  error):
    """Whatever a reader raises (``files.recover`` itself is meant to raise only two kinds)."""
    bad = orphan(from_template("tee"), time.time())

    def broken(path):
        raise error

    monkeypatch.setattr(files, "recover", broken)
    assert window.offer_recovery() == 0
    assert len(dialogs.errors) == 1 and bad.name in dialogs.errors[0] and dialogs.questions == []
    assert not bad.exists() and (files.autosave_dir() / "quarantine" / bad.name).exists()


def test_a_project_the_window_cannot_show_is_quarantined_and_the_window_keeps_its_own(window, dialogs, monkeypatch):
    window.set_project(from_template("tee"))
    before = window.project
    bad = orphan(from_template("skirt"), time.time())
    real = window.set_project

    def refuse_the_skirt(project, path=None):
        if project.pattern.name == "skirt":
            raise RuntimeError("cannot draw it")
        real(project, path)

    monkeypatch.setattr(window, "set_project", refuse_the_skirt)
    dialogs.answers[:] = [Yes]
    assert window.offer_recovery() == 0
    assert window.project == before
    assert len(dialogs.errors) == 1 and "cannot draw it" in dialogs.errors[0] and not bad.exists()
    assert (files.autosave_dir() / "quarantine" / bad.name).exists() and files.recoverable() == []


def test_the_app_offers_recovery_from_its_event_loop_once_the_window_is_shown(qapp, monkeypatch, tmp_path):
    """``main()`` in this process with a stand-in window: recovery is not run before the event loop starts."""
    import app.ui.main_window
    from app.main import main

    monkeypatch.setenv("DIFFGI_STUDIO_HOME", str(tmp_path / "home"))
    calls: list = []

    class Window:
        def __init__(self, *args, **kwargs):
            self.undo = type("Undo", (), {"clear": lambda self: None, "setClean": lambda self: None})()

        def new_from_template(self, family):
            calls.append(("template", family))

        def show(self):
            calls.append("show")

        def offer_recovery(self):
            calls.append(("offer_recovery", QThread.currentThread().loopLevel()))
            QTimer.singleShot(0, QApplication.instance().quit)

    monkeypatch.setattr(app.ui.main_window, "StudioWindow", Window)
    QTimer.singleShot(20_000, QApplication.instance().quit)  # never hangs, whatever main() does
    assert main([]) == 0
    assert calls == [("template", "tee"), "show", ("offer_recovery", 1)]

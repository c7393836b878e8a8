"""When an edit is draped: at once when nothing drapes (no debounce wait), once the edits pause otherwise."""

from __future__ import annotations

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from helpers import studio_window, tiny_drape_pipeline  # noqa: E402

from app.model import edits  # noqa: E402


@pytest.fixture(scope="module")
def pipe():
    return tiny_drape_pipeline()


def test_an_isolated_edit_drapes_at_once_and_a_run_of_edits_drapes_its_last(qtbot, tmp_path, monkeypatch, pipe):
    w = studio_window(qtbot, tmp_path, monkeypatch, lambda: pipe, isolate=False, preview=False)
    sent = []
    submit = w.drapes.submit
    monkeypatch.setattr(w.drapes, "submit", lambda pattern, **kw: sent.append(pattern) or submit(pattern, **kw))

    def settled() -> bool:
        return w.last_result is not None and not w.drapes.busy and not w._drape_timer.isActive()

    w.new_from_template("tee")
    qtbot.waitUntil(settled, timeout=60_000)
    i = w.project.pattern.panel("front").vertices.index((20.0, 62.0))
    sent.clear()
    w.commit(edits.move_vertex(w.project, "front", i, (20.1, 62.0)), "edit 0")
    assert len(sent) == 1 and sent[0] == w.project.pattern  # sent within the edit: no debounce wait
    for k in range(1, 6):  # while that drape runs: held back, and only the last of them sent
        w.commit(edits.move_vertex(w.project, "front", i, (20.0 + 0.1 * (k + 1), 62.0)), f"edit {k}")
    assert len(sent) == 1
    qtbot.waitUntil(lambda: settled() and len(sent) == 2, timeout=60_000)
    assert sent[1] == w.project.pattern
    assert not w._drape_timer.isActive() and not w._drape_on_its_way()  # settled: no trailing drape is left to send
    w.close()

"""Autosave and recovery without Qt: every orphan listed newest first with its time, never a temporary nor a
quarantined file; ``recover`` raises only ``ValueError``/``FileNotFoundError`` (naming the file), whatever the
autosave holds; ``quarantine`` sets a file aside for good."""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.model import files
from app.model.files import autosave_path, quarantine, recover, recoverable, write_autosave
from app.model.project import Project, from_template


@pytest.fixture
def home(tmp_path, monkeypatch):
    monkeypatch.setenv("DIFFGI_STUDIO_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait(30)
    return p.pid


def orphan(project: Project, written: float, source: str | None = None) -> Path:
    """The autosave of a crashed session (a dead pid), last written at ``written`` (s since the epoch)."""
    path = write_autosave(project, source, path=autosave_path(dead_pid()))
    os.utime(path, (written, written))
    return path


def test_every_orphan_is_listed_newest_first_with_its_time_and_nothing_else(home):
    now = time.time()
    older = orphan(from_template("tee"), now - 300)
    newest = orphan(from_template("skirt"), now - 100, source="/work/skirt.dgs")
    middle = orphan(from_template("tee"), now - 200)
    write_autosave(from_template("tee"))  # this session's: alive
    live = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        write_autosave(from_template("tee"), path=autosave_path(live.pid))  # another running session's
        dead = dead_pid()
        folder = files.autosave_dir()
        stale = folder / f".session-{dead}.dgs.tmp-{dead}-0123abcd.dgs"  # a crashed session's unfinished write
        stale.write_text("{half")
        (folder / "session-x.dgs").write_text("{}")  # not a session's
        quarantine(orphan(from_template("tee"), now))  # set aside earlier: never offered again
        found = recoverable()
    finally:
        live.stdin.close()
        live.wait(30)
    assert found == [newest, middle, older]
    assert [o.time for o in found] == pytest.approx([now - 100, now - 200, now - 300], abs=1e-3)
    assert [o.pid for o in found] == [int(p.stem.split("-")[1]) for p in (newest, middle, older)]
    assert not stale.exists()  # the crashed writes' temporaries are cleaned up, never listed
    project, source, when = recover(found[0])
    assert project.pattern.name == "skirt" and source == "/work/skirt.dgs" and when == pytest.approx(now, abs=60)


def _autosave_text(project: Project, **info) -> str:
    d = files.project_to_dict(project)
    d["autosave"] = {"pid": 1, "time": time.time(), "source": None, **info}
    return json.dumps(d)


def _with(text: str, **top) -> str:
    d = json.loads(text)
    d.update(top)
    return json.dumps(d)


TEE = _autosave_text(from_template("tee"))
DAMAGED = {
    "garbage bytes": b"\x89PNG\r\n\x1a\n\x00\xff\xfe garbage",
    "empty": b"",
    "truncated": TEE[: len(TEE) // 2].encode(),
    "a list, not an object": b"[1, 2, 3]",
    "pattern of the wrong type": _with(TEE, pattern=5).encode(),
    "offsets of the wrong type": _with(TEE, offsets=[1, 2]).encode(),
    "seed a string": _with(TEE, seed="seven").encode(),
    "autosave info a list": _with(TEE, autosave=[1]).encode(),
    "source a number": _autosave_text(from_template("tee"), source=7).encode(),
    "time a string": _autosave_text(from_template("tee"), time="yesterday").encode(),
    "time a huge number": _autosave_text(from_template("tee")).replace('"time": ', '"time": 1e999, "x": ', 1).encode(),
    "seed a huge number": _with(TEE, seed=10**400).encode(),
    "a number of 5000 digits": TEE.replace('"seed": 0', '"seed": ' + "9" * 5000).encode(),
    "nested 100000 deep": b"[" * 100_000 + b"]" * 100_000,
}


@pytest.mark.parametrize("kind", list(DAMAGED))
def test_a_damaged_autosave_is_refused_with_a_value_error_naming_the_file(home, kind):
    path = orphan(from_template("tee"), time.time())
    path.write_bytes(DAMAGED[kind])
    with pytest.raises(ValueError) as got:
        recover(path)
    assert str(path) in str(got.value)
    assert len(str(got.value)) < 2000
    with pytest.raises(FileNotFoundError, match="no such autosave"):
        recover(path.with_name("session-0.dgs"))


@pytest.mark.parametrize("error", [KeyError("pattern"), TypeError("'int' object is not iterable"),
                                   OverflowError("cannot convert float infinity to integer"), RecursionError(),
                                   AttributeError("'list' object has no attribute 'get'"), IndexError("x" * 10_000)])
def test_any_other_error_of_the_project_reader_comes_out_as_a_value_error(home, monkeypatch, error):
    path = orphan(from_template("tee"), time.time())

    def broken(d, source):
        raise error

    monkeypatch.setattr(files, "project_from_dict", broken)
    with pytest.raises(ValueError, match=type(error).__name__) as got:
        recover(path)
    assert str(path) in str(got.value) and len(str(got.value)) < 1000 and got.value.__cause__ is error


def test_a_value_error_that_does_not_name_the_file_gets_its_name(home, monkeypatch):
    path = orphan(from_template("tee"), time.time())

    def vague(d, source):
        raise ValueError("could not convert string to float: 'abc'")

    monkeypatch.setattr(files, "project_from_dict", vague)
    with pytest.raises(ValueError, match="could not convert string to float") as got:
        recover(path)
    assert str(got.value).startswith(f"{path}: not a readable autosave")


def test_quarantine_sets_files_aside_under_new_names(home):
    first = orphan(from_template("tee"), time.time())
    name = first.name
    moved = quarantine(first)
    assert moved == files.autosave_dir() / "quarantine" / name and not first.exists()
    first.write_text("{again")  # the same name once more (a pid used again)
    assert quarantine(first) == files.autosave_dir() / "quarantine" / name.replace(".dgs", ".1.dgs")
    assert recoverable() == []


# -- structure-aware mutation of a real autosave --------------------------------------------------------------
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(10**30), max_value=10**30) | st.sampled_from(
        [10**400, -(10**400), 2**63, -1, 0]) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8)
    | st.sampled_from(["", "front", "back", "tee", "\x00", "..", "/" * 300]),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12)


def _mutate(node, data, depth: int = 0):
    """``node`` with one change somewhere below it: a value replaced, a key or element removed or added, a value
    wrapped in a list, a list element repeated."""
    if isinstance(node, dict | list) and node and depth < 12 and data.draw(st.integers(0, 2)) > 0:
        key = data.draw(st.sampled_from(list(node) if isinstance(node, dict) else list(range(len(node)))))
        op = data.draw(st.sampled_from(["descend", "descend", "replace", "delete", "wrap", "repeat"]))
        if op == "descend":
            node[key] = _mutate(node[key], data, depth + 1)
        elif op == "replace":
            node[key] = data.draw(JSON_VALUES)
        elif op == "delete":
            del node[key]
        elif op == "wrap":
            node[key] = [node[key]]
        elif isinstance(node, list):
            node.insert(key, copy.deepcopy(node[key]))
        else:
            node[data.draw(st.text(max_size=6))] = copy.deepcopy(node[key])
        return node
    return data.draw(JSON_VALUES)


BASE = json.loads(_autosave_text(from_template("tee", seed=3), source="/work/tee.dgs"))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_recover_on_mutated_autosaves_returns_a_project_or_raises_only_value_or_file_errors(tmp_path_factory, data):
    d = copy.deepcopy(BASE)
    for _ in range(data.draw(st.integers(1, 4))):
        d = _mutate(d, data)
    text = json.dumps(d)
    if data.draw(st.booleans()):  # and sometimes the bytes: cut short, or a byte changed
        cut = data.draw(st.integers(0, len(text)))
        text = text[:cut] if data.draw(st.booleans()) else text[:cut] + data.draw(st.characters()) + text[cut + 1:]
    path = tmp_path_factory.getbasetemp() / "mutated" / "session-1.dgs"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        project, source, when = recover(path)
    except (ValueError, FileNotFoundError) as exc:
        assert str(path) in str(exc)
        return
    assert isinstance(project, Project)
    assert source is None or isinstance(source, str)
    assert isinstance(when, float) and math.isfinite(when)

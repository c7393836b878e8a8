"""Atomic writes: old or new content after a ``kill -9`` at any moment, fsync of the file before the rename and of
the folder after it, stale temporaries of dead writers removed (never a live writer's), and atomic folders."""

from __future__ import annotations

import errno
import os
import random
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import diffgi.atomic
from diffgi.atomic import atomic_dir, atomic_path, is_temporary, remove_stale_temporaries, write_text_atomic

KILLS = 30
LINES = 20_000  # 1001-character lines: a 20 MB file


def content(version: int) -> str:
    """The text of one version of the big file: every line carries the version, so a mix of two shows."""
    return f"{version:09d}{'x' * 991}\n" * LINES


# The writer loads diffgi/atomic.py alone (it imports only the standard library): 30 starts of the package
# (torch) would take longer than the kills.
WRITER = textwrap.dedent("""
    import importlib.util, sys
    spec = importlib.util.spec_from_file_location("atomic_under_test", sys.argv[1])
    atomic = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(atomic)
    target, version = sys.argv[2], int(sys.argv[3])
    print("ready", flush=True)
    while True:
        atomic.write_text_atomic(target, (f"{version:09d}" + "x" * 991 + "\\n") * LINES)
        print(version, flush=True)
        version += 1
""").replace("LINES", str(LINES))


def _dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait(30)
    return p.pid


def _version_on_disk(path: Path) -> int | None:
    """The version the file holds (``None``: no file); fails unless it is one whole version."""
    if not path.exists():
        return None
    text = path.read_text(encoding="utf-8")
    assert text[:9].isdigit(), f"{path}: a partial file ({len(text)} characters)"
    version = int(text[:9])
    assert text == content(version), f"{path}: a partial or mixed file ({len(text)} characters)"
    return version


def test_kill_9_at_random_moments_leaves_old_or_new_and_the_next_write_removes_the_temporary(tmp_path):
    rng = random.Random(1)
    target = tmp_path / "big.txt"
    on_disk, kills_leaving_a_temporary, t0 = None, 0, time.monotonic()
    for kill in range(KILLS):
        first = (kill + 1) * 1000  # the versions this writer writes: first, first + 1, ...
        child = subprocess.Popen([sys.executable, "-c", WRITER, diffgi.atomic.__file__, str(target), str(first)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == "ready"
            with pytest.raises(subprocess.TimeoutExpired):  # a random moment of the write loop; the writer runs on
                child.wait(rng.uniform(0.0, 0.25))
            child.send_signal(signal.SIGKILL)
            child.wait(30)  # reaped: its pid is no longer a running process
            done = [int(x) for x in child.stdout.read().split()]
        finally:
            if child.poll() is None:
                child.kill()
                child.wait(30)
            child.stdout.close()
        assert child.returncode == -signal.SIGKILL
        old = done[-1] if done else on_disk
        new = first + len(done)  # the write under way when the kill came
        got = _version_on_disk(target)
        assert got in (old, new), (kill, got, old, new)
        temporaries = [p for p in tmp_path.iterdir() if p != target]
        assert all(is_temporary(p.name) and p.name.startswith(".big.txt.tmp-") for p in temporaries), temporaries
        if done:  # the writer's first write removed every earlier temporary: at most its own unfinished one is left
            assert len(temporaries) <= 1 and all(p.name.startswith(f".big.txt.tmp-{child.pid}-") for p in temporaries)
        kills_leaving_a_temporary += bool(temporaries)
        on_disk = got
    assert kills_leaving_a_temporary >= 1  # the cleanup below had something to do
    write_text_atomic(target, "final\n")
    assert target.read_text() == "final\n"
    assert [p.name for p in tmp_path.iterdir()] == ["big.txt"]  # no temporary of the killed writers remains
    assert time.monotonic() - t0 < 60


def _fsync_log(monkeypatch) -> list[tuple]:
    """Record every ``os.fsync`` (what it flushed: a folder or a file, and its inode) and ``os.replace``."""
    log: list[tuple] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        st = os.fstat(fd)
        log.append(("fsync", "folder" if stat.S_ISDIR(st.st_mode) else "file", st.st_ino))
        return real_fsync(fd)

    def replace(src, dst, *args, **kwargs):
        log.append(("replace", Path(dst).name))
        return real_replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    return log


def test_the_file_is_fsynced_before_the_rename_and_the_folder_after_it(tmp_path, monkeypatch):
    log = _fsync_log(monkeypatch)
    target = tmp_path / "p.json"
    write_text_atomic(target, "{}")
    folder = tmp_path.stat().st_ino
    assert log == [("fsync", "file", target.stat().st_ino), ("replace", "p.json"), ("fsync", "folder", folder)]
    log.clear()
    with atomic_path(tmp_path / "w.bin") as tmp:
        tmp.write_bytes(b"\x00" * 10)
    assert log == [("fsync", "file", (tmp_path / "w.bin").stat().st_ino), ("replace", "w.bin"),
                   ("fsync", "folder", folder)]


def test_atomic_dir_fsyncs_every_file_and_folder_before_the_swap_and_the_parent_after(tmp_path, monkeypatch):
    target = tmp_path / "model"
    with atomic_dir(target) as tmp:
        (tmp / "old.txt").write_text("old")
    log = _fsync_log(monkeypatch)
    with atomic_dir(target) as tmp:
        (tmp / "sub").mkdir()
        (tmp / "sub" / "a.bin").write_bytes(b"a")
        (tmp / "b.txt").write_text("b")
    ino = {p.name: p.stat().st_ino for p in (target / "sub" / "a.bin", target / "b.txt", target / "sub", target)}
    first_replace = log.index(("replace", "x"))  # the old folder moved aside
    before = set(log[:first_replace])
    assert {("fsync", "file", ino["a.bin"]), ("fsync", "file", ino["b.txt"]), ("fsync", "folder", ino["sub"]),
            ("fsync", "folder", ino["model"])} <= before
    assert log[first_replace + 1:] == [("replace", "model"), ("fsync", "folder", tmp_path.stat().st_ino)]
    assert sorted(p.name for p in target.iterdir()) == ["b.txt", "sub"]


def test_platforms_without_folder_fsync_still_write_and_a_disk_error_leaves_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "p.txt"
    target.write_text("old")
    real_fsync, real_open = os.fsync, os.open

    def no_folder_fsync(fd):
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "Invalid argument")
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", no_folder_fsync)
    write_text_atomic(target, "new")
    assert target.read_text() == "new"

    def no_folder_open(path, flags, *args, **kwargs):  # as on Windows: a folder cannot be opened
        if os.path.isdir(path):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", no_folder_open)
    write_text_atomic(target, "newer")
    assert target.read_text() == "newer"

    def failing_disk(fd):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, "fsync", failing_disk)
    with pytest.raises(OSError, match="Input/output"):
        write_text_atomic(target, "lost")
    assert target.read_text() == "newer"
    assert [p.name for p in tmp_path.iterdir()] == ["p.txt"]


def test_temporaries_are_named_after_target_and_writer_and_keep_the_suffix(tmp_path):
    with atomic_path(tmp_path / "tee.dgs") as tmp:
        name = tmp.name
        tmp.write_text("x")
    prefix = f".tee.dgs.tmp-{os.getpid()}-"
    assert name.startswith(prefix) and name.endswith(".dgs") and len(name) == len(prefix) + 8 + len(".dgs")
    int(name[len(prefix):len(prefix) + 8], 16)
    assert is_temporary(name)
    assert not is_temporary("tee.dgs") and not is_temporary(".tee.dgs.notes")
    assert not is_temporary(".tee.dgs.tmp-12-0123abcd.json")  # the suffix is not the target's


def test_a_live_writers_temporary_stays_a_dead_or_old_ones_goes(tmp_path):
    live = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        dead, me, hour_ago = _dead_pid(), os.getpid(), time.time() - 2 * 3600
        names = {
            "live": f".tee.dgs.tmp-{live.pid}-0123abcd.dgs",
            "live, hours old (pid since reused)": f".tee.dgs.tmp-{live.pid}-89abcdef.dgs",
            "dead": f".tee.dgs.tmp-{dead}-00000000.dgs",
            "this process, hours old": f".tee.dgs.tmp-{me}-11111111.dgs",
            "another target's dead": f".skirt.dgs.tmp-{dead}-22222222.dgs",
            "not a temporary": ".tee.dgs.notes",
        }
        for key, name in names.items():
            (tmp_path / name).write_text(key)
        for key in ("live, hours old (pid since reused)", "this process, hours old"):
            os.utime(tmp_path / names[key], (hour_ago, hour_ago))
        write_text_atomic(tmp_path / "tee.dgs", "saved")
        kept = {p.name for p in tmp_path.iterdir()} - {"tee.dgs"}
        assert kept == {names[k] for k in ("live", "this process, hours old", "another target's dead",
                                           "not a temporary")}
        removed = remove_stale_temporaries(tmp_path)  # every target's
        assert [p.name for p in removed] == [names["another target's dead"]]
        live.stdin.close()
        live.wait(30)  # the writer ended: its temporary is stale now
        assert [p.name for p in remove_stale_temporaries(tmp_path, "tee.dgs")] == [names["live"]]
    finally:
        if live.poll() is None:
            live.kill()
            live.wait(30)


def test_atomic_dir_replaces_whole_or_not_at_all(tmp_path):
    target = tmp_path / "model"
    with atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("first")
    assert (target / "a.txt").read_text() == "first"
    with pytest.raises(RuntimeError):
        with atomic_dir(target) as tmp:
            (tmp / "b.txt").write_text("half")
            raise RuntimeError("crash mid-write")
    assert sorted(p.name for p in target.iterdir()) == ["a.txt"]  # the previous folder, untouched
    with atomic_dir(target) as tmp:
        (tmp / "c.txt").write_text("second")
    assert sorted(p.name for p in target.iterdir()) == ["c.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]  # no temporary folders left


def test_a_folder_writer_killed_between_its_two_renames_gets_the_old_folder_back(tmp_path):
    """The kill came after the old folder was moved aside and before the new one was renamed in."""
    dead = _dead_pid()
    aside = tmp_path / f".model.old-{dead}-0badc0de"
    (aside / "x").mkdir(parents=True)
    (aside / "x" / "a.txt").write_text("previous")
    new = tmp_path / f".model.tmp-{dead}-0c0ffee0"
    new.mkdir()
    (new / "a.txt").write_text("unfinished")
    removed = remove_stale_temporaries(tmp_path, "model")
    assert sorted(p.name for p in removed) == sorted([aside.name, new.name])
    assert [p.name for p in tmp_path.iterdir()] == ["model"]
    assert (tmp_path / "model" / "a.txt").read_text() == "previous"
    (tmp_path / f".model.tmp-{dead}-0c0ffee1").mkdir()  # and the next write of the folder removes what is left
    with atomic_dir(tmp_path / "model") as tmp:
        (tmp / "b.txt").write_text("next")
    assert [p.name for p in tmp_path.iterdir()] == ["model"]
    assert [p.name for p in (tmp_path / "model").iterdir()] == ["b.txt"]

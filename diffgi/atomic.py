"""Atomic file writes: write to a temporary file beside the target, flush it to disk, then rename.

A crash, a ``kill -9``, an exception or a power loss mid-write leaves the previous file (or nothing) in
place, never a truncated one: the temporary is fsynced before the rename and the folder after it.

Temporaries are hidden and named after their target and their writer,
``.{target name}.tmp-{pid}-{8 hex digits}{target suffix}`` (``.tee.dgs.tmp-4242-0f3a9b1c.dgs``), so that
writers choosing a format by extension still work and a temporary left by a killed writer can be told
apart. Each write first removes the stale temporaries of its target: those of a process that no longer
runs, and those older than :data:`STALE_AFTER_S` (a pid since reused), never this process's.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import time
from collections.abc import Iterator
from pathlib import Path


def _default_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _default_mode()
STALE_AFTER_S = 3600.0  # a temporary this old is stale even if a process of its pid runs (the pid was reused)
_UNSUPPORTED = {errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EBADF}  # fsync not supported here
# .{name}.{tmp|old}-{pid}-{token}{suffix}: a temporary file or folder, or a folder being replaced (old)
_TEMPORARY = re.compile(r"\.(?P<name>.+)\.(?P<kind>tmp|old)-(?P<pid>[0-9]+)-[0-9a-f]{8}(?P<suffix>(\.[^.]*)?)",
                        re.DOTALL)
_LEGACY_DIR = re.compile(r"\.(?P<name>.+)\.(?P<kind>partial|old)-[a-z0-9_]{8}", re.DOTALL)  # mkdtemp's, before


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine (this process counts; ``pid <= 0`` does not)."""
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    if os.name == "nt":  # os.kill(pid, 0) would end the process there
        import ctypes

        kernel32 = ctypes.windll.kernel32  # type: ignore[attr-defined]
        handle = kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return kernel32.GetLastError() == 5  # ERROR_ACCESS_DENIED: it runs, as another user
        try:
            code = ctypes.c_ulong()
            return bool(kernel32.GetExitCodeProcess(handle, ctypes.byref(code))) and code.value == 259  # STILL_ACTIVE
        finally:
            kernel32.CloseHandle(handle)
    try:
        os.kill(pid, 0)
    except PermissionError:
        return True
    except (OSError, OverflowError):
        return False
    return True


def is_temporary(name: str) -> bool:
    """Whether a file or folder name is one of this module's temporaries (never a project or an autosave)."""
    m = _TEMPORARY.fullmatch(name)
    return m is not None and Path(m["name"]).suffix == m["suffix"]


def _temporary(target: Path, kind: str = "tmp") -> Path:
    """A fresh temporary name beside ``target`` (``kind`` ``tmp``: the new content; ``old``: the replaced folder)."""
    return target.with_name(f".{target.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}{target.suffix}")


def _is_stale(path: Path, pid: int | None, now: float) -> bool:
    if pid == os.getpid():
        return False  # this process's: another thread may be writing it
    if pid is not None and not pid_alive(pid):
        return True
    try:
        return now - path.lstat().st_mtime > STALE_AFTER_S
    except OSError:
        return False


def remove_stale_temporaries(folder: str | os.PathLike[str], name: str | None = None) -> list[Path]:
    """Remove the stale temporaries in ``folder`` of the target ``name`` (of every target: ``None``).

    Stale: left by a process that no longer runs, or older than :data:`STALE_AFTER_S` and not this process's.
    A folder that :func:`atomic_dir` had moved aside when its writer died is put back if the target is missing
    (the writer died between the two renames), else removed. Nothing here raises: a temporary that cannot be
    removed is left for the next write.

    Returns:
        The temporaries removed (or put back).
    """
    folder = Path(folder)
    now = time.time()
    removed = []
    try:
        entries = [e.name for e in os.scandir(folder) if e.name.startswith("." + (name + "." if name else ""))]
    except OSError:
        return removed
    for entry in entries:
        m = _TEMPORARY.fullmatch(entry)
        if m is not None and Path(m["name"]).suffix == m["suffix"]:
            pid: int | None = int(m["pid"])
        elif (m := _LEGACY_DIR.fullmatch(entry)) is not None and (folder / entry).is_dir():
            pid = None  # no pid in the name: stale by age only
        else:
            continue
        if name is not None and m["name"] != name:
            continue
        path = folder / entry
        if not _is_stale(path, pid, now):
            continue
        try:
            if path.is_dir() and not path.is_symlink():
                target = folder / m["name"]
                if m["kind"] == "old" and (path / "x").exists() and not os.path.lexists(target):
                    os.replace(path / "x", target)  # the previous folder, back in its place
                    fsync_dir(folder)
                shutil.rmtree(path)
            else:
                path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed


def fsync_dir(folder: str | os.PathLike[str]) -> None:
    """Flush a folder's entries (renames, new files) to disk; a no-op where folders cannot be fsynced (Windows).

    Raises:
        OSError: the disk reported an error.
    """
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # the platform does not open folders (Windows)
    _fsync_fd(fd)


def fsync_file(path: str | os.PathLike[str]) -> None:
    """Flush a written file's content to disk.

    Raises:
        OSError: the file cannot be opened, or the disk reported an error.
    """
    _fsync_fd(os.open(path, os.O_RDWR if os.name == "nt" else os.O_RDONLY))  # Windows flushes writable handles only


def _fsync_fd(fd: int) -> None:
    """fsync and close ``fd``; a platform that cannot fsync it is not an error, a disk error is."""
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in _UNSUPPORTED:
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; fsync it and rename it onto ``path`` on success.

    The temporary (``.{name}.tmp-{pid}-{token}{suffix}``) keeps the target's suffix so that writers choosing
    a format by extension (OpenImageIO, Pillow) pick the right one. Stale temporaries of the same target
    are removed first (:func:`remove_stale_temporaries`); the folder is fsynced after the rename.

    Raises:
        FileNotFoundError: the target's folder does not exist.
        OSError: nothing was written to the temporary, or the disk reported an error (the target is untouched).
    """
    target = Path(path)
    folder = target.parent
    if not folder.is_dir():
        raise FileNotFoundError(f"{target}: folder {folder} does not exist")
    remove_stale_temporaries(folder, target.name)
    while True:
        tmp = _temporary(target)
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            break
        except FileExistsError:
            continue
    try:
        yield tmp
        if not tmp.exists() or tmp.stat().st_size == 0:
            raise OSError(f"{target}: nothing was written")
        os.chmod(tmp, _FILE_MODE)  # the usual permissions, whatever the writer made
        fsync_file(tmp)
        os.replace(tmp, target)
        fsync_dir(folder)
    finally:
        if os.path.lexists(tmp):
            tmp.unlink()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically and durably (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _fsync_tree(root: Path) -> None:
    """fsync every file and folder under ``root`` (``root`` included), deepest first; links are not followed."""
    for here, _, names in os.walk(root, topdown=False):
        for name in names:
            p = Path(here) / name
            if not p.is_symlink():
                fsync_file(p)
        fsync_dir(here)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it takes the place of ``path``.

    The new folder's files are fsynced, an existing ``path`` moved aside (``.{name}.old-{pid}-{token}``), the
    new folder renamed in, the parent folder fsynced and the old one deleted; on an exception the temporary
    folder is removed and ``path`` is left as it was. Stale temporaries of ``path`` are removed first, and an
    old folder whose writer died mid-swap is put back.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target.parent, target.name)
    while True:
        tmp = _temporary(target)
        try:
            tmp.mkdir()
            break
        except FileExistsError:
            continue
    os.chmod(tmp, _FILE_MODE | ((_FILE_MODE & 0o444) >> 2))  # the usual folder permissions
    try:
        yield tmp
        _fsync_tree(tmp)
        if target.exists():
            old = _temporary(target, "old")
            old.mkdir()
            os.replace(target, old / "x")
            os.replace(tmp, target)
            fsync_dir(target.parent)
            shutil.rmtree(old)
        else:
            os.replace(tmp, target)
            fsync_dir(target.parent)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def read_json(path: str | os.PathLike[str], what: str = "file", max_bytes: int = 64 * 2**20):
    """The parsed JSON of ``path`` (UTF-8), a file of at most ``max_bytes`` bytes (default 64 MiB).

    Raises:
        FileNotFoundError: ``{path}: no such {what}``.
        ValueError: ``{path}: not valid JSON (...)`` for a malformed or non-UTF-8 file, one nested too deep
            to parse, or one larger than ``max_bytes``.
        OSError: the file exists but cannot be read.
    """
    import json

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}")
    size = path.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{path}: {size / 2**20:.1f} MiB is too large for a {what} (at most "
                         f"{max_bytes / 2**20:g} MiB are read)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except RecursionError as exc:
        raise ValueError(f"{path}: not valid JSON (nested too deeply to read); is it a {what}?") from exc
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError, and numbers of too many digits
        raise ValueError(f"{path}: not valid JSON ({exc}); is it a {what}?") from exc

"""A fast look at a graded ASCII DXF file before the DXF library reads it: its blocks with the size their text
names, and a copy of the file with the other sizes' block contents left out, so that reading one size of a
graded file costs about what reading an ungraded one does.

Only whole ``(group code, value)`` pairs are matched: a value line is never taken for a group code, because the
values matched here (``BLOCK``, ``ENDBLK``, ``Size: ...``) are never integers.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass

# literal-led patterns (fast to search); the group code line before each value is checked apart
_BLOCK = re.compile(rb"\nBLOCK\r?\n")
_ENDBLK = re.compile(rb"\nENDBLK\r?\n")
_POINT = re.compile(rb"\nPOINT\r?\n")
_SIZE = re.compile(rb"size[ \t]*:[ \t]*([^\r\n]*)")


@dataclass(frozen=True)
class Block:
    """A block definition: its name, the size its text names (``None``: none), byte offsets of its content
    (from its first entity to its ``ENDBLK``) and how many ``POINT`` entities (turn, curve, notch points) it holds."""

    name: str
    size: str | None
    body: tuple[int, int]
    points: int = 0


@dataclass(frozen=True)
class Scan:
    """What :func:`scan` found: the blocks in file order, the sizes in order of appearance and the sample size."""

    blocks: tuple[Block, ...]
    sizes: tuple[str, ...]
    sample_size: str | None


def _text(b: bytes) -> str:
    return b.decode("utf-8", errors="replace").strip()


def _header_end(data: bytes, start: int) -> tuple[str, int] | None:
    """The name of the block whose ``0 BLOCK`` pair starts at ``start``, and the offset of its first entity."""
    pos = start
    lines = data[start:start + 8192].split(b"\n")
    name = ""
    offset = 0
    for i in range(0, len(lines) - 1, 2):
        code, value = lines[i].strip(), lines[i + 1]
        if i > 0 and code == b"0":
            return name, pos + offset
        if code == b"2" and not name:
            name = _text(value)
        offset += len(lines[i]) + len(lines[i + 1]) + 2
    return None


def _code_before(data: bytes, value_start: int) -> bytes:
    """The (stripped) line before the line that starts at ``value_start``."""
    end = value_start - 1
    if end > 0 and data[end - 1:end] == b"\r":
        end -= 1
    start = data.rfind(b"\n", 0, end) + 1
    return data[start:end].strip()


def _pairs(data: bytes, pattern: re.Pattern, code: bytes) -> list[int]:
    """Offsets of the group-code lines of the ``(code, value)`` pairs whose value line ``pattern`` matches."""
    out = []
    for m in pattern.finditer(data):
        value_start = m.start() + 1
        if _code_before(data, value_start) == code:
            out.append(data.rfind(b"\n", 0, value_start - 1) + 1)
    return out


def _text_values(data: bytes, low: bytes, pattern: re.Pattern) -> list[tuple[int, str]]:
    """``(offset, value)`` of text values (group codes 1 and 3) whose line starts with ``pattern`` (lower case)."""
    out = []
    for m in pattern.finditer(low):
        line_start = low.rfind(b"\n", 0, m.start()) + 1
        if low[line_start:m.start()].strip() or _code_before(low, line_start) not in (b"1", b"3"):
            continue
        out.append((m.start(), _text(data[m.start(1):m.end(1)])))
    return out


def scan(data: bytes) -> Scan | None:
    """The blocks and sizes of an ASCII DXF file's content, or ``None`` when it cannot be scanned this way
    (binary DXF, or blocks whose ends do not match)."""
    if data[:22].startswith(b"AutoCAD Binary DXF"):
        return None
    starts, ends = _pairs(data, _BLOCK, b"0"), _pairs(data, _ENDBLK, b"0")
    if not starts or len(starts) != len(ends):
        return None
    low = data.lower()
    texts = _text_values(data, low, _SIZE)
    samples = _text_values(data, low, re.compile(rb"sample[ \t]+size[ \t]*:[ \t]*([^\r\n]*)"))
    at = [t[0] for t in texts]
    points = _pairs(data, _POINT, b"0")
    blocks, sizes = [], []
    for s, e in zip(starts, ends, strict=True):
        head = _header_end(data, s)
        if head is None or not s < head[1] <= e:
            return None
        i = bisect.bisect_left(at, head[1])
        size = texts[i][1] if i < len(at) and at[i] < e and texts[i][1] else None
        if size:
            sizes.append(size)
        count = bisect.bisect_left(points, e) - bisect.bisect_left(points, head[1])
        blocks.append(Block(head[0], size, (head[1], e), count))
    return Scan(tuple(blocks), tuple(dict.fromkeys(sizes)), samples[0][1] if samples else None)


def without_sizes(data: bytes, found: Scan, keep: str) -> bytes:
    """The file with the content of every block of a size other than ``keep`` left out (the blocks stay, empty)."""
    parts, pos = [], 0
    for b in found.blocks:
        if b.size is not None and b.size != keep:
            parts.append(data[pos:b.body[0]])
            pos = b.body[1]
    parts.append(data[pos:])
    return b"".join(parts)

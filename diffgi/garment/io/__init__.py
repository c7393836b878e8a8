"""Sewing-pattern file formats, and :func:`read_any` / :func:`load_any`, which tell them apart by content.

Formats: the native pattern JSON, DiffGI Studio projects (``.dgs``, the pattern they hold), GarmentCode
specifications, the NeurIPS'21 Garment-Pattern-Generator specifications, and DXF-AAMA/ASTM.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from diffgi.garment.pattern import Pattern

KINDS = ("native", "project", "garmentcode", "neurips21", "dxf")
PROJECT_FORMAT = "diffgi-studio-project"  # the app's project files: the native pattern under "pattern"
MAX_JSON_BYTES = 64 * 1024 * 1024


@dataclass
class PatternFile:
    """A pattern file as read: the pattern and what the file said about it.

    Attributes:
        format: one of :data:`KINDS`.
        pattern: its panels (cm) and seams.
        units: the file's length unit (``"cm"``, ``"mm"``, ``"in"``, ...).
        units_source: where the unit came from (``"format"``: the format fixes it; ``"units_in_meter"`` for
            specifications; for DXF ``"annotation"``, ``"header"``, ``"annotation+header"`` or ``"dimensions"``).
        sizes: the sizes of a graded file (empty when not graded).
        size: the size read (``None`` when not graded).
        warnings: what was guessed, mended or left out, one line each.
    """

    format: str
    pattern: Pattern
    units: str = "cm"
    units_source: str = "format"
    sizes: list[str] = field(default_factory=list)
    size: str | None = None
    warnings: list[str] = field(default_factory=list)


def _json(path: Path):
    if path.stat().st_size > MAX_JSON_BYTES:
        raise ValueError(f"{path}: {path.stat().st_size / 1e6:.0f} MB is more than a pattern file holds")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: looks like JSON but is not valid ({exc})") from exc


def sniff(path: str | os.PathLike[str]) -> str:
    """The format of a pattern file from its content: one of :data:`KINDS`.

    Raises:
        FileNotFoundError: no such file.
        ValueError: none of the known formats.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such pattern file")
    with open(path, "rb") as f:
        head = f.read(4096)
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff").lstrip()
    if text.startswith("{"):
        d = _json(path)
        if isinstance(d, dict) and d.get("format") == PROJECT_FORMAT:
            return "project"
        if isinstance(d, dict) and isinstance(d.get("pattern"), dict) and "panels" in d["pattern"]:
            from diffgi.garment.io.garmentcode import spec_format

            return spec_format(d)
        if isinstance(d, dict) and "panels" in d:
            return "native"
        raise ValueError(f"{path}: a JSON file, but neither a native pattern, a project nor a GarmentCode or "
                         "NeurIPS'21 specification")
    lines = [ln.strip() for ln in text.splitlines()[:4]]
    if len(lines) >= 2 and lines[0] == "0" and lines[1] in ("SECTION", "EOF"):
        return "dxf"
    raise ValueError(f"{path}: not a pattern file (native JSON, project, GarmentCode/NeurIPS'21 JSON or DXF-AAMA)")


def read_any(path: str | os.PathLike[str], size: str | None = None) -> PatternFile:
    """Read a pattern file of any known format (told apart by content).

    Args:
        path: the file.
        size: for a graded DXF file, the size to read (default: its sample size); other formats have none.

    Raises:
        FileNotFoundError: no such file.
        ValueError: an unknown format, a malformed file (the message names the file and the element), or a size
            that the file does not have.
    """
    kind = sniff(path)
    if kind == "dxf":
        from diffgi.garment.io.dxf import read_dxf

        got = read_dxf(path, size)
        return PatternFile("dxf", got.pattern, got.units.name, got.units.source, got.sizes, got.size, got.warnings)
    if size is not None:
        raise ValueError(f"{path}: a {kind} file has no sizes to choose from")
    if kind == "native":
        from diffgi.garment.io.native import load_pattern

        return PatternFile(kind, load_pattern(path))
    if kind == "project":
        from diffgi.garment.io.native import pattern_from_dict

        return PatternFile(kind, pattern_from_dict(_json(Path(path)).get("pattern"), str(path), validate=False))
    import warnings as w

    from diffgi.garment.io.garmentcode import load_garmentcode

    with w.catch_warnings(record=True) as caught:
        w.simplefilter("always")
        pattern = load_garmentcode(path)
    props = _json(Path(path)).get("properties")
    per_m = props.get("units_in_meter", 100) if isinstance(props, dict) else 100
    units = {1: "m", 100: "cm", 1000: "mm"}.get(per_m, "in" if abs(float(per_m) - 39.37) < 0.01 else
                                                 f"1/{per_m:g} m")
    return PatternFile(kind, pattern, units, "units_in_meter", warnings=[str(c.message) for c in caught])


def load_any(path: str | os.PathLike[str], size: str | None = None) -> Pattern:
    """The pattern of a file of any known format (see :func:`read_any`)."""
    return read_any(path, size).pattern

"""Sewing-pattern file formats, and :func:`load_any`, which tells them apart by content."""

from __future__ import annotations

import json
import os
from pathlib import Path

from diffgi.garment.pattern import Pattern

KINDS = ("native", "garmentcode", "dxf")


def sniff(path: str | os.PathLike[str]) -> str:
    """The format of a pattern file from its content: ``native``, ``garmentcode`` or ``dxf``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: none of the known formats.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such pattern file")
    head = path.read_bytes()[:4096]
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff").lstrip()
    if text.startswith("{"):
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: looks like JSON but is not valid ({exc})") from exc
        if isinstance(d, dict) and isinstance(d.get("pattern"), dict) and "panels" in d["pattern"]:
            return "garmentcode"
        if isinstance(d, dict) and "panels" in d:
            return "native"
        raise ValueError(f"{path}: a JSON file, but neither a native pattern nor a GarmentCode specification")
    lines = [ln.strip() for ln in text.splitlines()[:4]]
    if len(lines) >= 2 and lines[0] == "0" and lines[1] in ("SECTION", "EOF"):
        return "dxf"
    raise ValueError(f"{path}: not a pattern file (native JSON, GarmentCode JSON or DXF-AAMA)")


def load_any(path: str | os.PathLike[str]) -> Pattern:
    """Load a native pattern, a GarmentCode specification or a DXF-AAMA file, told apart by content."""
    kind = sniff(path)
    if kind == "native":
        from diffgi.garment.io.native import load_pattern

        return load_pattern(path)
    if kind == "garmentcode":
        from diffgi.garment.io.garmentcode import load_garmentcode

        return load_garmentcode(path)
    from diffgi.garment.io.dxf import load_dxf

    return load_dxf(path)

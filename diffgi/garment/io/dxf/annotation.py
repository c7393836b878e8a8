"""The system and annotation texts of AAMA/ASTM pattern files: ``Key: Value`` lines such as ``Piece Name: FRONT``,
``Size: 36``, ``Quantity: 2``, ``Units: METRIC``, ``Sample Size: 38``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

_LINE = re.compile(r"^\s*([A-Za-z][A-Za-z _\-/]*?)\s*:\s*(.*?)\s*$")
PIECE_KEYS = ("piece name", "size", "quantity", "annotation")
STYLE_KEYS = ("units", "sample size", "style name", "grade rule table", "size list", "number of sizes")
MAX_QUANTITY = 1000


def entity_texts(entities) -> list[str]:
    """The text lines of the TEXT and MTEXT entities among ``entities`` (MTEXT paragraphs split, formatting
    codes removed)."""
    out = []
    for e in entities:
        kind = e.dxftype()
        if kind == "TEXT":
            text = str(e.dxf.get("text", ""))
        elif kind == "MTEXT":
            text = e.plain_text()
        else:
            continue
        out += [ln for ln in text.replace("\r", "\n").split("\n") if ln.strip()]
    return out


@dataclass
class Annotation:
    """What a piece's (or the style's) texts say.

    Attributes:
        fields: ``{lower-case key: value}`` of the ``Key: Value`` lines (the first of each key).
        lines: every text line, in order.
    """

    fields: dict[str, str] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)

    @classmethod
    def parse(cls, lines: list[str]) -> Annotation:
        """Read ``Key: Value`` lines (keys case-insensitive, repeated keys keep the first value)."""
        found: dict[str, str] = {}
        for ln in lines:
            m = _LINE.match(ln)
            if m:
                found.setdefault(" ".join(m.group(1).lower().replace("_", " ").split()), m.group(2))
        return cls(found, list(lines))

    def get(self, key: str) -> str | None:
        """The value of ``key`` (lower case), or ``None``."""
        v = self.fields.get(key)
        return v if v else None

    @property
    def quantity(self) -> int:
        """``Quantity:`` as an int (1 when absent or unreadable)."""
        v = self.get("quantity")
        m = re.match(r"\s*(\d+)", v or "")
        return min(max(int(m.group(1)), 1), MAX_QUANTITY) if m else 1

    def other_lines(self) -> tuple[str, ...]:
        """The lines a piece keeps as its annotation: all but piece name, quantity and the cut-instruction
        ``Annotation:`` line (which the model holds apart)."""
        out = []
        for ln in self.lines:
            m = _LINE.match(ln)
            key = " ".join(m.group(1).lower().split()) if m else ""
            if key not in ("piece name", "quantity", "annotation"):
                out.append(ln.strip())
        return tuple(out)


def units_word(text: str | None) -> str | None:
    """``"in"`` for ``ENGLISH``/``INCH``, ``"metric"`` for ``METRIC``, ``"mm"``/``"cm"`` when named, else ``None``."""
    if not text:
        return None
    t = text.strip().lower()
    if t.startswith(("english", "inch", "imperial")) or t in ("in", '"'):
        return "in"
    if t.startswith(("millimet", "mm")):
        return "mm"
    if t.startswith(("centimet", "cm")):
        return "cm"
    if t.startswith("metric"):
        return "metric"
    return None


def size_key(size: str) -> tuple:
    """A sort key that orders sizes numerically when they are numbers (``'8' < '10'``), as written otherwise."""
    try:
        return (0, float(size), size)
    except ValueError:
        return (1, 0.0, size)

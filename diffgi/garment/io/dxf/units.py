"""The length unit of a pattern file: what its annotation text says, what its header says, and (when they are
absent, ambiguous or disagree) what makes the pieces garment-sized.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TO_CM = {"in": 2.54, "mm": 0.1, "cm": 1.0, "m": 100.0, "ft": 30.48}
INSUNITS = {1: "in", 2: "ft", 4: "mm", 5: "cm", 6: "m"}
TYPICAL_PIECE_CM = 70.0  # the largest piece of a garment pattern is typically about this long
PLAUSIBLE_CM = (8.0, 300.0)  # ... and never shorter or longer than this


@dataclass(frozen=True)
class Units:
    """A file's unit and where it came from.

    Attributes:
        name: ``"in"``, ``"mm"``, ``"cm"``, ``"m"`` or ``"ft"``.
        source: ``"annotation"``, ``"header"``, ``"annotation+header"`` or ``"dimensions"``.
        note: why the choice was made, when it was not plain (a disagreement, an ambiguous ``METRIC``).
    """

    name: str
    source: str
    note: str = ""

    @property
    def to_cm(self) -> float:
        """Centimetres per file unit."""
        return TO_CM[self.name]


def _fit(extent: float, unit: str) -> float:
    """How far (log ratio) the largest piece would be from a typical one in this unit."""
    return abs(math.log(max(extent * TO_CM[unit], 1e-12) / TYPICAL_PIECE_CM))


def _plausible(extent: float, unit: str) -> bool:
    lo, hi = PLAUSIBLE_CM
    return lo <= extent * TO_CM[unit] <= hi


def decide_units(annotation: str | None, insunits: int | None, measurement: int | None, extent: float) -> Units:
    """The unit of a file.

    Args:
        annotation: what its text says: ``"in"``, ``"mm"``, ``"cm"``, ``"metric"`` (mm or cm) or ``None``.
        insunits: the header's ``$INSUNITS`` (1 in, 4 mm, 5 cm, 6 m; 0 or ``None``: not given).
        measurement: the header's ``$MEASUREMENT`` (0 imperial, 1 metric; ``None``: not given).
        extent: the largest piece's longest side, in file units.

    A declared unit that would make the largest piece implausible (under 8 cm or over 3 m) loses to one that
    makes it plausible; ``METRIC`` picks mm or cm by the typical size of a piece.
    """
    header = INSUNITS.get(int(insunits)) if insunits else None
    if header is None and measurement in (0, 1):
        header = "in" if measurement == 0 else "metric"
    candidates: list[tuple[str, str]] = []  # (unit, source) in order of trust
    for word, source in ((annotation, "annotation"), (header, "header")):
        if word is None:
            continue
        for unit in (("mm", "cm") if word == "metric" else (word,)):
            candidates.append((unit, source))
    if annotation and header:
        both = [u for u, s in candidates if s == "annotation" and (u, "header") in candidates]
        if both:  # they agree (METRIC and a metric header: the header says which)
            unit = both[0] if len(both) == 1 else min(both, key=lambda u: _fit(extent, u))
            others = [u for u, _ in candidates if _plausible(extent, u)]
            if not _plausible(extent, unit) and others:
                alt = min(others, key=lambda u: _fit(extent, u))
                return Units(alt, "annotation", f"the header says {unit}, which would make the largest piece "
                                                f"{extent * TO_CM[unit]:.0f} cm; read as {alt}")
            return Units(unit, "annotation+header")
    if candidates:
        first_source = candidates[0][1]
        declared = [u for u, s in candidates if s == first_source]
        unit = min(declared, key=lambda u: _fit(extent, u))
        note = ""
        if len(declared) > 1:
            note = f"'METRIC' read as {unit} (the largest piece is {extent * TO_CM[unit]:.0f} cm)"
        if not _plausible(extent, unit):
            others = [u for u, _ in candidates if _plausible(extent, u)]
            if others:
                alt = min(others, key=lambda u: _fit(extent, u))
                src = next(s for u, s in candidates if u == alt)
                return Units(alt, src, f"the {first_source} says {unit}, which would make the largest piece "
                                       f"{extent * TO_CM[unit]:.0f} cm; read as {alt}")
        elif annotation and header and {u for u, s in candidates if s == "header"} != set(declared):
            note = (note + "; " if note else "") + f"the header says {header}, the annotation {annotation}"
        return Units(unit, first_source, note)
    unit = min(("mm", "cm", "in"), key=lambda u: _fit(extent, u))
    return Units(unit, "dimensions", f"no unit in the file: read as {unit} (the largest piece is "
                                     f"{extent * TO_CM[unit]:.0f} cm)")

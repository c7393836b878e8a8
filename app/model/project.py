"""The DiffGI Studio project: a pattern plus what the app keeps around it, and its file.

A :class:`Project` is immutable; every edit makes a new one (that is what the
undo stack stores). Beside the :class:`~diffgi.garment.pattern.Pattern` it
holds where each panel sits on the canvas (cm, ``y`` up; moving a panel there
does not change the garment), which panels are edited symmetrically, the
template it came from (so the sleeve tool can re-make sleeves) and the drape
seed.

The project file (``.dgs``) is JSON: ``{"format": "diffgi-studio-project",
"version": 1, "pattern": <native pattern>, ...}``, written atomically.
:func:`open_any` also opens native patterns, GarmentCode specifications and
DXF-AAMA files, told apart by content.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from diffgi.garment.pattern import Pattern
from diffgi.garment.templates import Body, Design

FORMAT, VERSION, SUFFIX = "diffgi-studio-project", 1, ".dgs"
GAP_CM = 8.0  # between panels laid out side by side
ROW_CM = 150.0  # new panels are laid out in rows about this wide


@dataclass(frozen=True)
class Template:
    """The template a project started from: family, body measurements and design parameters."""

    family: str
    body: Body = Body()
    design: Design = Design()


@dataclass(frozen=True)
class Project:
    """Everything the app saves.

    Attributes:
        pattern: the panels and seams (cm).
        offsets: canvas position (cm) of each panel's own origin, by name.
        symmetric: names of panels edited as mirror halves about their centre line.
        template: where the pattern came from, or ``None`` (drawn or imported).
        seed: the drape's noise seed.
        wrong_side: names of panels cut with the fabric's wrong side out (a cutting
            instruction shown in the panel list and added to the labels of exported
            patterns; the drape is the same).
        body: the measurements of the body the garment is made for, when not its template's
            (an imported GarmentCode file: the average body it was drafted on); ``None``: the
            template's, or ``Body()``. See :attr:`body_measurements`.
    """

    pattern: Pattern
    offsets: dict[str, tuple[float, float]] = field(default_factory=dict)
    symmetric: frozenset[str] = frozenset()
    template: Template | None = None
    seed: int = 0
    wrong_side: frozenset[str] = frozenset()
    body: Body | None = None

    @property
    def body_measurements(self) -> Body:
        """The body the garment is made for: :attr:`body`, else the template's, else ``Body()``."""
        if self.body is not None:
            return self.body
        return self.template.body if self.template is not None else Body()

    def __post_init__(self) -> None:
        missing = [n for n in self.pattern.panel_names if n not in self.offsets]
        if missing or set(self.offsets) - set(self.pattern.panel_names):
            object.__setattr__(self, "offsets", arrange(self.pattern, self.offsets))

    def __hash__(self) -> int:  # offsets is a dict: hash by identity of the parts that matter
        return hash((self.pattern, tuple(sorted(self.offsets.items())), self.symmetric, self.template, self.seed,
                     self.wrong_side, self.body))

    def with_pattern(self, pattern: Pattern, **changes) -> Project:
        """This project with another pattern (offsets of renamed or removed panels dropped, new ones placed)."""
        return replace(self, pattern=pattern, **changes)


def arrange(pattern: Pattern, keep: dict[str, tuple[float, float]] | None = None,
            row_cm: float = ROW_CM) -> dict[str, tuple[float, float]]:
    """Canvas offsets: the ones in ``keep`` for panels that still exist; new panels go in rows,
    ``GAP_CM`` apart, a row at most about ``row_cm`` wide, the rows below what is already placed."""
    import numpy as np

    keep = keep or {}
    out = {n: tuple(map(float, keep[n])) for n in pattern.panel_names if n in keep}
    placed = [(out[p.name], p.outline()) for p in pattern.panels if p.name in out]
    top = min((xy[1] + o[:, 1].min() for xy, o in placed), default=0.0)  # new rows go under the kept panels
    x, row_top, row_h = 0.0, top - (GAP_CM if placed else 0.0), 0.0
    for p in pattern.panels:
        if p.name in out:
            continue
        o = p.outline()
        w, h = np.ptp(o[:, 0]), np.ptp(o[:, 1])
        if x > 0 and x + w > row_cm:  # start a new row
            row_top -= row_h + GAP_CM
            x, row_h = 0.0, 0.0
        out[p.name] = (float(x - o[:, 0].min()), float(row_top - h - o[:, 1].min()))
        x += w + GAP_CM
        row_h = max(row_h, h)
    return out


def project_to_dict(project: Project) -> dict:
    """A JSON-ready dict of the project."""
    from diffgi.garment.io.native import pattern_to_dict

    t = project.template
    return {
        "format": FORMAT,
        "version": VERSION,
        "pattern": pattern_to_dict(project.pattern),
        "offsets": {n: list(xy) for n, xy in project.offsets.items()},
        "symmetric": sorted(project.symmetric),
        "template": None if t is None else {"family": t.family, "body": asdict(t.body), "design": asdict(t.design)},
        "seed": project.seed,
        "wrong_side": sorted(project.wrong_side),
        **({"body": asdict(project.body)} if project.body is not None else {}),
    }


def _dataclass(cls, d: object, what: str):
    """A :class:`Body` or :class:`Design` from its JSON object: known entries only, each a finite number within
    ``±LIMIT_CM`` (``ValueError`` naming ``what`` and the entry otherwise)."""
    from diffgi.garment.io.native import LIMIT_CM, finite, show

    if not isinstance(d, dict):
        raise ValueError(f"{what} must be an object, got {show(d)}")
    known = {f.name for f in fields(cls)}
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"{what}: unknown entries {sorted(unknown)}")
    return cls(**{k: finite(v, f"{what} {k}", LIMIT_CM) for k, v in d.items()})


def project_from_dict(d: dict, source: str = "project") -> Project:
    """Inverse of :func:`project_to_dict`.

    The pattern is read by :func:`diffgi.garment.io.native.pattern_from_dict` (structure checked, not
    validated); offsets must be finite ``[x, y]`` within ``±1e6`` cm, panel name lists lists of strings, the
    seed a whole number in ``0 .. 2**63 - 1``.

    Raises:
        ValueError: not a project, a newer version, or a malformed entry (named, with ``source``).
    """
    from diffgi.garment.io.native import finite, pattern_from_dict, show
    from diffgi.garment.templates import FAMILIES

    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{source}: not a DiffGI Studio project (no \"format\": \"{FORMAT}\")")
    version = d.get("version", VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise ValueError(f"{source}: the project version must be a whole number, got {show(version)}")
    if version > VERSION:
        raise ValueError(f"{source}: project version {version} is newer than this DiffGI Studio reads")
    if not isinstance(d.get("pattern"), dict):
        raise ValueError(f"{source}: the project has no \"pattern\" object")
    pattern = pattern_from_dict(d["pattern"], source, validate=False)
    for p in pattern.panels:  # the canvas draws every outline: one that cannot be sampled is refused here, named
        try:
            if len(p.outline()) == 0:
                raise ValueError("the outline has no points")
        except (ValueError, IndexError) as exc:
            raise ValueError(f"{source}: panel {p.name!r}: cannot draw its outline ({exc})") from exc
    try:
        raw = d.get("offsets", {})
        if not isinstance(raw, dict):
            raise ValueError(f"offsets must be an object {{panel name: [x, y]}}, got {show(raw)}")
        offsets = {}
        for n, xy in raw.items():
            if not isinstance(xy, list) or len(xy) != 2:
                raise ValueError(f"offset of {show(n)} must be [x, y], got {show(xy)}")
            offsets[n] = (finite(xy[0], f"offset of {show(n)} x", 1e6), finite(xy[1], f"offset of {show(n)} y", 1e6))
        names = {}
        for key in ("symmetric", "wrong_side"):
            got = d.get(key, [])
            if not isinstance(got, list) or not all(isinstance(n, str) for n in got):
                raise ValueError(f"{key} must be a list of panel names, got {show(got)}")
            names[key] = frozenset(got)
        t = d.get("template")
        if t is not None and not (isinstance(t, dict) and t.get("family") in FAMILIES):
            raise ValueError(f"template must be null or an object with a \"family\" of {', '.join(FAMILIES)}, "
                             f"got {show(t)}")
        template = None if t is None else Template(t["family"], _dataclass(Body, t.get("body", {}), "template body"),
                                                   _dataclass(Design, t.get("design", {}), "template design"))
        seed = d.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise ValueError(f"seed must be a whole number in 0..2**63 - 1, got {show(seed)}")
        body = d.get("body")
        body = None if body is None else _dataclass(Body, body, "body")
        return Project(pattern, offsets, names["symmetric"], template, seed, names["wrong_side"], body)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{source}: malformed project ({exc})") from exc


def save_project(path: str | os.PathLike[str], project: Project) -> None:
    """Write the project file atomically: a crash mid-write leaves the previous file as it was."""
    from diffgi.atomic import write_text_atomic

    write_text_atomic(path, json.dumps(project_to_dict(project), indent=1) + "\n")


def load_project(path: str | os.PathLike[str]) -> Project:
    """Read a project file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not JSON (or too large, or nested too deeply), or not a valid project; the message names
            the file and the element.
        OSError: the file cannot be read.
    """
    from diffgi.atomic import read_json

    return project_from_dict(read_json(path, "project file"), str(path))


def sniff_project(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a project file (by content)."""
    head = Path(path).read_bytes()[:512].decode("utf-8", errors="replace")
    return f'"{FORMAT}"' in head


def open_any(path: str | os.PathLike[str], size: str | None = None) -> tuple[Project, str]:
    """A project from a project file, a native pattern, a GarmentCode or NeurIPS'21 specification or a DXF-AAMA
    file (``size``: the size of a graded DXF file, default its sample size).

    Returns:
        ``(project, kind)`` with kind ``project``, ``native``, ``garmentcode``, ``neurips21`` or ``dxf``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: none of these formats, or a malformed file (the message says what is wrong).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if sniff_project(path):
        return load_project(path), "project"
    got = import_pattern(path, size)
    return Project(got.pattern), got.format


def import_pattern(path: str | os.PathLike[str], size: str | None = None):
    """Read a pattern file of any format but a project: a :class:`diffgi.garment.io.PatternFile` (its pattern,
    units, sizes, the size read and warnings)."""
    from diffgi.garment.io import read_any

    return read_any(path, size)


def from_template(family: str, body: Body = Body(), design: Design = Design(), seed: int = 0) -> Project:
    """A new project from a template family (see :mod:`diffgi.garment.templates`)."""
    from diffgi.garment import templates

    return Project(templates.make(family, body, design), template=Template(family, body, design), seed=seed)

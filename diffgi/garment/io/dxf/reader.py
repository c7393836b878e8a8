"""Read DXF-AAMA/ASTM pattern files as CAD systems write them.

A piece is a block (or, in files without blocks, a closed outline in model space). Its outline on layer 1 may
be one closed polyline or any mix of polylines, lines, arcs and splines end to end; turn points (layer 2) give
its corners when present, the geometry otherwise; curve points (layer 3) make smooth edges. Notches (4), the
mirror line (6), the grain line (7), internal lines (8) and cut-outs (11), drill holes (13) and the annotation
text are kept. A graded file holds every size as its own block: one size is read (the sample size unless
another is asked for). Units come from the annotation text, the header, or the pieces' size.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from diffgi.garment.io.dxf import geometry, pieces, scan
from diffgi.garment.io.dxf.annotation import Annotation, entity_texts, size_key, units_word
from diffgi.garment.io.dxf.units import Units, decide_units
from diffgi.garment.pattern import Edge, Panel, Pattern

log = logging.getLogger(__name__)

MAX_FILE_BYTES = 256 * 1024 * 1024
FAST_BYTES = 2 * 1024 * 1024  # a graded file larger than this is scanned first and only one size read
MAX_MARKS = 10_000  # POINT entities (turn, curve, notch, drill points) of one piece
MAX_PIECES = 5000
MAX_CORNERS = 1000  # corners (edges) of one piece
L_BOUNDARY, L_TURN, L_CURVE, L_NOTCH, L_MIRROR, L_GRAIN, L_INTERNAL, L_CUTOUT, L_DRILL = (
    1, 2, 3, 4, 6, 7, 8, 11, 13)


@dataclass
class DxfPattern:
    """What a DXF file held.

    Attributes:
        pattern: the pieces of the chosen size as panels (cm, counter-clockwise); no seams, no placements.
        units: the file's unit and where it was found.
        sizes: the sizes of a graded file in order (empty when not graded).
        size: the size read (``None`` when not graded).
        sample_size: the sample size the file names, if any.
        warnings: what was guessed, mended or left out, one line each.
    """

    pattern: Pattern
    units: Units
    sizes: list[str] = field(default_factory=list)
    size: str | None = None
    sample_size: str | None = None
    warnings: list[str] = field(default_factory=list)


@dataclass
class _Piece:
    name: str
    entities: list
    note: Annotation
    size: str | None


@contextlib.contextmanager
def _quiet_ezdxf():
    """ezdxf's warnings (e.g. "recovered invalid integer value") go to this module's log at debug level, not
    to the user's terminal."""

    class Forward(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            log.debug("ezdxf: %s", record.getMessage())

    lib = logging.getLogger("ezdxf")
    handler, propagate = Forward(), lib.propagate
    lib.addHandler(handler)
    lib.propagate = False
    try:
        yield
    finally:
        lib.removeHandler(handler)
        lib.propagate = propagate


def _layer(entity) -> int | None:
    """The AAMA layer number of an entity (``"1"``, ``"L1"``, ``"Layer 1"`` -> 1), ``None`` if not numbered."""
    try:
        name = entity.dxf.get("layer", "")
    except Exception:  # noqa: BLE001 - an entity type ezdxf cannot describe
        return None
    return _layer_number(str(name))


@functools.lru_cache(maxsize=1024)
def _layer_number(name: str) -> int | None:
    m = re.fullmatch(r"\D*?(\d{1,3})", name.strip())
    return int(m.group(1)) if m else None


def _read_doc(path: Path, data: bytes | None = None):
    """The ezdxf document of the file (or of ``data``, a reduced copy of it), recover mode if need be."""
    import tempfile

    import ezdxf
    from ezdxf import recover

    with contextlib.ExitStack() as stack:
        source = str(path)
        if data is not None:
            tmp = stack.enter_context(tempfile.TemporaryDirectory())
            source = os.path.join(tmp, path.name)
            with open(source, "wb") as f:
                f.write(data)
        stack.enter_context(_quiet_ezdxf())
        try:
            return ezdxf.readfile(source)
        except Exception as first:  # noqa: BLE001 - ezdxf raises many types; recover mode is the fallback
            log.debug("%s: plain read failed (%r); recover mode", path, first)
        try:
            doc, _ = recover.readfile(source)
            return doc
        except Exception as exc:  # noqa: BLE001 - any failure of the DXF library is a bad file to the user
            raise ValueError(f"{path}: not a readable DXF file ({type(exc).__name__}: {exc})") from exc


def _one_size(path: Path, size: str | None, warn) -> tuple[object, tuple[list[str], str | None, str | None] | None]:
    """The document, and for a large graded file ``(sizes, chosen, sample)``: then only the chosen size's blocks
    are read (see :mod:`~diffgi.garment.io.dxf.scan`)."""
    nbytes = path.stat().st_size
    if nbytes > MAX_FILE_BYTES:
        raise ValueError(f"{path}: {nbytes / 1e6:.0f} MB is more than a pattern file holds "
                         f"({MAX_FILE_BYTES / 1e6:.0f} MB at most)")
    if nbytes < FAST_BYTES:
        return _read_doc(path), None
    data = path.read_bytes()
    found = scan.scan(data)
    crowded = [b for b in found.blocks if b.points > MAX_MARKS] if found is not None else []
    if crowded:  # refused before the DXF library spends seconds parsing them
        raise ValueError(f"{path}: piece {crowded[0].name!r} has {crowded[0].points} points (turn, curve, notch "
                         f"and drill points; a piece holds at most {MAX_MARKS})")
    if found is None or len(found.sizes) < 2:
        return _read_doc(path), None
    sizes, chosen = _pick_size(list(found.sizes), found.sample_size, size, warn, str(path))
    return _read_doc(path, scan.without_sizes(data, found, chosen)), (sizes, chosen, found.sample_size)


def _pick_size(sizes: list[str], sample: str | None, size: str | None, warn, where: str) -> tuple[list[str], str]:
    """The sizes in order (numerically when they are numbers) and the one to read."""
    if all(size_key(s)[0] == 0 for s in sizes):
        sizes = sorted(sizes, key=size_key)
    if size is not None:
        if size not in sizes:
            raise ValueError(f"{where}: no size {size!r}; the file has sizes {', '.join(sizes)}")
        return sizes, size
    if sample in sizes:
        return sizes, sample
    chosen = sizes[len(sizes) // 2]
    warn(f"no sample size in the file{f' ({sample!r} is not one of its sizes)' if sample else ''}; "
         f"read size {chosen}")
    return sizes, chosen


def _pieces(doc) -> tuple[list[_Piece], list[str]]:
    """The pattern pieces of a document and the style's text lines (texts outside pieces)."""
    found: list[_Piece] = []
    style: list[str] = []
    for block in doc.blocks:
        name = str(block.name)
        if name.startswith("*") or name.upper().startswith("A$"):
            continue
        ents = list(block)
        texts = entity_texts(ents)
        if any(_layer(e) == L_BOUNDARY and e.dxftype() not in ("TEXT", "MTEXT", "POINT") for e in ents):
            note = Annotation.parse(texts)
            found.append(_Piece(note.get("piece name") or name, ents, note, note.get("size")))
        else:
            style += texts
        if len(found) > MAX_PIECES:
            raise ValueError(f"more than {MAX_PIECES} pieces")
    msp = [e for e in doc.modelspace() if e.dxftype() != "INSERT"]
    style += entity_texts(msp)
    if not found:  # no blocks: every closed outline in model space is a piece
        runs = [p for e in msp if _layer(e) == L_BOUNDARY and (p := geometry.entity_points(e, 1e-3)) is not None]
        loops, _ = geometry.chain(runs, 1e-3 * _diag(runs))
        for k, loop in enumerate(loops):
            inside = [e for e in msp if _layer(e) != L_BOUNDARY and _within(e, loop)]
            note = Annotation.parse(entity_texts(inside))
            found.append(_Piece(note.get("piece name") or f"piece{k + 1}", [_Loop(loop)] + inside, note,
                                note.get("size")))
    return found, style


class _Loop:
    """A model-space outline standing in for a piece's boundary entities."""

    def __init__(self, loop):
        self.loop = loop

    def dxftype(self) -> str:
        return "_LOOP"


def _within(entity, loop: np.ndarray) -> bool:
    from shapely.geometry import Point, Polygon

    try:
        q = entity.dxf.get("insert") or entity.dxf.get("location") or entity.dxf.get("start")
    except Exception:  # noqa: BLE001 - an entity type ezdxf cannot describe
        return False
    return q is not None and bool(Polygon(loop).buffer(0).contains(Point(q[0], q[1])))


def _diag(runs: list[np.ndarray]) -> float:
    if not runs:
        return 1.0
    pts = np.concatenate(runs)
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) or 1.0


def _points_of(ents, layer: int) -> np.ndarray:
    """``(M, 2)`` POINT locations (and CIRCLE centres) on a layer."""
    out = []
    for e in ents:
        if _layer(e) != layer:
            continue
        if e.dxftype() == "POINT":
            out.append(tuple(e.dxf.location)[:2])
        elif e.dxftype() == "CIRCLE" and layer == L_DRILL:
            out.append(tuple(e.dxf.center)[:2])
    if len(out) > MAX_MARKS:
        raise ValueError(f"more than {MAX_MARKS} points on layer {layer}")
    a = np.array(out, dtype=np.float64).reshape(-1, 2)
    return a[np.isfinite(a).all(axis=1)]


def _runs_of(ents, layer: int, flatness: float) -> list[np.ndarray]:
    return [p for e in ents if _layer(e) == layer and (p := geometry.entity_points(e, flatness)) is not None]


def _outline(piece: _Piece, flatness: float, warn) -> tuple[np.ndarray, list[np.ndarray]]:
    """The piece's outline (counter-clockwise, file units) and other closed loops on its boundary layer."""
    runs = [e.loop for e in piece.entities if e.dxftype() == "_LOOP"] or _runs_of(piece.entities, L_BOUNDARY,
                                                                                 flatness)
    if not runs:
        raise ValueError("no outline on layer 1")
    diag = _diag(runs)
    loops, left = geometry.chain(runs, max(1e-4 * diag, flatness))
    if not loops:  # ends that do not quite meet: a wider tolerance, said
        loops, left = geometry.chain(runs, 5e-3 * diag)
        if loops:
            warn(f"the outline's entities meet only within {5e-3 * diag:.3g} units; joined")
    if not loops:
        ends = np.concatenate([[r[0], r[-1]] for r in runs])
        raise ValueError(f"the outline on layer 1 does not close ({len(runs)} entities, {len(ends)} ends)")
    loops.sort(key=lambda lp: -abs(geometry.signed_area(lp)))
    if abs(geometry.signed_area(loops[0])) <= (1e-6 * diag) ** 2:
        raise ValueError("the outline on layer 1 encloses no area")
    outline = loops[0] if geometry.signed_area(loops[0]) > 0 else loops[0][::-1]
    if left:
        warn(f"{len(left)} entities on layer 1 are not part of the outline; left out")
    return outline, loops[1:]


def _edges(loop: np.ndarray, corners: np.ndarray, curve: np.ndarray) -> tuple[list, list[Edge]]:
    """Vertices and edges between consecutive corners; runs of curve points become splines."""
    verts, edges = [], []
    n = len(loop)
    for a, b in zip(corners, np.roll(corners, -1), strict=True):
        verts.append((float(loop[a, 0]), float(loop[a, 1])))
        idx = np.arange(a + 1, b if b > a else b + n) % n
        inner = tuple((float(x), float(y)) for x, y in loop[idx])
        if not inner:
            edges.append(Edge())
        elif curve[idx].all():
            edges.append(Edge("spline", inner))
        else:
            edges.append(Edge("polyline", inner))
    return verts, edges


def _line_ends(ents, layer: int, flatness: float, scale: float):
    runs = _runs_of(ents, layer, flatness)
    if not runs:
        return None
    r = runs[0] * scale
    return ((float(r[0, 0]), float(r[0, 1])), (float(r[-1, 0]), float(r[-1, 1])))


def _panel(piece: _Piece, scale: float, warn) -> Panel:
    """One piece as a panel in centimetres."""
    flatness = 0.002 / scale  # 0.02 mm
    outline, others = _outline(piece, flatness, warn)
    loop = outline * scale
    tol = max(0.01, 1e-4 * float(np.ptp(loop, axis=0).max()))  # cm
    turns = _points_of(piece.entities, L_TURN) * scale
    curves = _points_of(piece.entities, L_CURVE) * scale
    loop, at = geometry.snap_marks(loop, np.concatenate([curves, turns]), tol)  # one pass: indices stay valid
    curve_at, turn_at = at[:len(curves)], at[len(curves):]
    is_curve = np.zeros(len(loop), dtype=bool)
    is_curve[curve_at[curve_at >= 0]] = True
    corners = np.unique(turn_at[turn_at >= 0])
    if len(turns) and len(corners) < 3:
        warn(f"only {len(corners)} of {len(turns)} turn points lie on the outline; corners found from its shape")
    if len(corners) < 3:
        corners = geometry.geometric_corners(loop, exclude=is_curve)
    if len(corners) > MAX_CORNERS:
        what = "turn points" if len(turns) else "sharp turns"
        raise ValueError(f"{len(corners)} corners on the outline (at most {MAX_CORNERS} are read): {what} "
                         f"every {np.ptp(loop, axis=0).max() / len(corners):.2g} cm")
    is_curve[corners] = False
    verts, edges = _edges(loop, corners, is_curve)
    marks = _notch_points(piece.entities, flatness, outline) * scale
    notches = [(k, t) for k, t, _ in geometry.nearest_on_loop(loop, corners, marks, max(1.0, 20 * tol)) if k >= 0]
    grain = _line_ends(piece.entities, L_GRAIN, flatness, scale)
    fold = _line_ends(piece.entities, L_MIRROR, flatness, scale)
    holes = _points_of(piece.entities, L_DRILL) * scale
    internal = [r * scale for r in _runs_of(piece.entities, L_INTERNAL, flatness)]
    internal += [r * scale for r in _runs_of(piece.entities, L_CUTOUT, flatness)] + [lp * scale for lp in others]
    if others:
        warn(f"{len(others)} closed loops on layer 1 inside the outline kept as internal lines")
    note = piece.note
    _bounded(loop, "the outline")
    for what, pts in (("a notch", marks), ("the grain line", grain), ("the mirror line", fold), ("a drill hole", holes),
                      *(("an internal line", r) for r in internal)):
        if pts is not None:
            _bounded(np.asarray(pts, dtype=np.float64).reshape(-1, 2), what)
    return Panel(
        name=piece.name, vertices=tuple(verts), edges=tuple(edges), notches=tuple(notches),
        grain_line=grain,
        internal_lines=tuple(tuple((float(x), float(y)) for x, y in r) for r in internal if len(r) >= 2),
        label=note.get("annotation") or "",
        drill_holes=tuple((float(x), float(y)) for x, y in holes),
        mirror_line=fold,
        quantity=note.quantity, annotation=note.other_lines(),
    )


LIMIT_CM = 10_000.0  # no pattern piece, nor any mark on it, lies farther than 100 m out


def _bounded(points_n2: np.ndarray, what: str) -> None:
    if len(points_n2) and (not np.isfinite(points_n2).all() or np.abs(points_n2).max() > LIMIT_CM):
        raise ValueError(f"{what} lies beyond +-{LIMIT_CM / 100:g} m (a broken coordinate or unit)")


def _notch_points(ents, flatness: float, outline: np.ndarray) -> np.ndarray:
    """Notch positions (file units): POINTs on layer 4, and the outline end of notch lines drawn there."""
    from scipy.spatial import cKDTree

    pts = [_points_of(ents, L_NOTCH)]
    runs = _runs_of(ents, L_NOTCH, flatness)[:MAX_MARKS]
    if runs:
        ends = np.stack([np.stack([r[0], r[-1]]) for r in runs])  # (R, 2, 2)
        d, _ = cKDTree(outline).query(ends.reshape(-1, 2))
        pts.append(ends[np.arange(len(runs)), d.reshape(-1, 2).argmin(axis=1)])
    return np.concatenate(pts).reshape(-1, 2)


def _extent(piece: _Piece) -> float:
    runs = [e.loop for e in piece.entities if e.dxftype() == "_LOOP"] or _runs_of(piece.entities, L_BOUNDARY, 1e-2)
    if not runs:
        return 0.0
    pts = np.concatenate(runs)
    return float(np.ptp(pts, axis=0).max())


def _choose_size(found: list[_Piece], style: Annotation, size: str | None, warn, where: str):
    sizes_seen = list(dict.fromkeys(p.size for p in found if p.size))
    sample = style.get("sample size") or next((p.note.get("sample size") for p in found
                                               if p.note.get("sample size")), None)
    if len(sizes_seen) < 2:
        if size is not None and size not in sizes_seen:
            raise ValueError(f"{where}: the file is not graded; there is no size {size!r} to choose")
        return [], (sizes_seen[0] if sizes_seen else None), sample, found
    sizes, chosen = _pick_size(sizes_seen, sample, size, warn, where)
    return sizes, chosen, sample, [p for p in found if p.size in (chosen, None)]


def read_dxf(path: str | os.PathLike[str], size: str | None = None) -> DxfPattern:
    """Read a DXF-AAMA/ASTM file: one size of its pieces as panels, its units, sizes and what was guessed.

    Args:
        path: the file.
        size: the size to read from a graded file (default: its sample size).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a readable DXF file, no pieces, a size the file does not have, or a piece whose outline
            cannot be made (the piece is named).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such DXF file")
    warnings: list[str] = []
    doc, graded = _one_size(path, size, warnings.append)
    try:
        found, style_lines = _pieces(doc)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - a malformed entity ezdxf lets through
        raise ValueError(f"{path}: malformed DXF content ({type(exc).__name__}: {exc})") from exc
    if not found:
        raise ValueError(f"{path}: no pattern pieces (no outline on layer 1)")
    style = Annotation.parse(style_lines)
    if graded is None:
        sizes, chosen, sample, chosen_pieces = _choose_size(found, style, size, warnings.append, str(path))
    else:
        (sizes, chosen, sample), chosen_pieces = graded, [p for p in found if p.size in (graded[1], None)]
    try:
        insunits = int(doc.header.get("$INSUNITS", 0) or 0)
        measurement = doc.header.get("$MEASUREMENT")
        measurement = int(measurement) if measurement is not None else None
    except (TypeError, ValueError, OverflowError):
        insunits, measurement = 0, None
    word = units_word(style.get("units")) or next((w for p in chosen_pieces if (w := units_word(p.note.get(
        "units")))), None)
    extent = max(_extent(p) for p in chosen_pieces)
    if not np.isfinite(extent) or extent <= 0:
        raise ValueError(f"{path}: the pieces have no size")
    units = decide_units(word, insunits, measurement, extent)
    if units.note:
        warnings.append(f"units: {units.note}")
    panels: list[Panel] = []
    names: set[str] = set()
    for piece in chosen_pieces:
        where = f"{path}: piece '{piece.name}'"
        try:
            panel = _panel(piece, units.to_cm, lambda m, w=where: warnings.append(f"{w}: {m}"))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from exc
        except Exception as exc:  # noqa: BLE001 - malformed entities surface as library errors
            raise ValueError(f"{where}: malformed DXF content ({type(exc).__name__}: {exc})") from exc
        panel = replace(panel, name=_unique(panel.name, names))
        panels += _mirrored(panel, names, warnings.append, where)
    pattern = Pattern(style.get("style name") or path.stem, tuple(panels))
    for p in pattern.panels:
        if (problem := p.problem()) is not None:
            warnings.append(f"{path}: piece '{p.name}': {problem}")
    return DxfPattern(pattern, units, sizes, chosen, sample, warnings)


def _unique(name: str, taken: set[str]) -> str:
    name = name.strip() or "piece"
    out, k = name, 2
    while out in taken:
        out, k = f"{name} {k}", k + 1
    taken.add(out)
    return out


def _mirrored(panel: Panel, names: set[str], warn, where: str) -> list[Panel]:
    """The panel unfolded along its mirror line, and with its mirrored copy when it is cut as a pair."""
    if panel.mirror_line is not None:
        whole = pieces.unfold(panel)
        if whole is not None:
            panel = whole
        else:
            warn(f"{where}: no straight edge lies on the mirror line; the piece is kept as drawn")
    out = [panel]
    if panel.quantity >= 2:
        out.append(pieces.mirrored_copy(panel, _unique(f"{panel.name}_mirrored", names)))
        if panel.quantity > 2:
            warn(f"{where}: quantity {panel.quantity}: imported as one mirrored pair")
    return out


def load_dxf(path: str | os.PathLike[str], size: str | None = None) -> Pattern:
    """The pattern of a DXF-AAMA/ASTM file (see :func:`read_dxf`)."""
    return read_dxf(path, size).pattern

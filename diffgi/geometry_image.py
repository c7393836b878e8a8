"""The DiffGI geometry image: position map, 2D TSDF, chart ids and metadata.

On disk a geometry image is a float EXR (through OpenImageIO) with channels
``P.X P.Y P.Z tsdf chart`` and its metadata as JSON in the string attribute
``diffgi:meta``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from diffgi.charts import ChartPlacement, Layout
from diffgi.image_io import write_image

CHANNELS = ("P.X", "P.Y", "P.Z", "tsdf", "chart")
META_ATTRIBUTE = "diffgi:meta"
FORMAT_VERSION = 1
TSDF_METHODS = ("exact", "edt")
# The generators' position frame around the standard mannequin: centre (m) and half-extent (m), so that
# x, z in [-1, 1] m and y in [0, 2] m map to [-1, 1] (diffgi.models.gi_tensor).
BODY_FRAME = ((0.0, 1.0, 0.0), 1.0)
MAX_RESOLUTION = 4096  # pixels a side of a stored image: a larger one is refused before its pixels are read
MAX_BASE_RESOLUTION = 4 * MAX_RESOLUTION
MAX_CHANNELS = 8
MAX_CHARTS = 10_000
MAX_META_CHARS = 16 * 2**20
LIMIT = 1e6  # |number| of UV bounds, canvas offsets, centre, scale, truncation and padding


def _number(x: object, what: str, lo: float, hi: float, whole: bool = False) -> float:
    """``x`` checked to be a JSON number (a whole one if ``whole``; never a bool), finite, in ``[lo, hi]``.

    Raises:
        ValueError: naming ``what``.
    """
    kinds = (int,) if whole else (int, float)
    ok = not isinstance(x, bool) and isinstance(x, kinds) and (lo <= x <= hi if isinstance(x, int) else True)
    if not (ok and math.isfinite(float(x)) and lo <= float(x) <= hi):  # no float() of an integer out of range
        raise ValueError(f"{what} must be a {'whole' if whole else 'finite'} number in [{lo:g}, {hi:g}], "
                         f"got {_show(x)}")
    return float(x)


def _numbers(x: object, n: int, what: str, limit: float = LIMIT) -> tuple[float, ...]:
    if not isinstance(x, list) or len(x) != n:
        raise ValueError(f"{what} must be a list of {n} numbers, got {_show(x)}")
    return tuple(_number(v, what, -limit, limit) for v in x)


def _show(x: object) -> str:
    try:
        text = json.dumps(x)
    except (TypeError, ValueError, RecursionError):
        text = f"<a {type(x).__name__}>"
    return text if len(text) <= 60 else text[:57] + "..."


def _chart(c: object, k: int) -> ChartPlacement:
    what = f"chart {k}"
    if not isinstance(c, dict) or not isinstance(c.get("name"), str):
        raise ValueError(f"{what} must be an object with a \"name\" string, got {_show(c)}")
    lo, hi = _numbers(c.get("uv_min"), 2, f"{what} uv_min"), _numbers(c.get("uv_max"), 2, f"{what} uv_max")
    if not (lo[0] <= hi[0] and lo[1] <= hi[1]):
        raise ValueError(f"{what}: uv_min {list(lo)} lies beyond uv_max {list(hi)}")
    return ChartPlacement(c["name"], lo, hi, int(_number(c.get("rotation"), f"{what} rotation", 0, 3, whole=True)),
                          _numbers(c.get("offset"), 2, f"{what} offset"))  # type: ignore[arg-type]


def _oiio_error(source=None) -> str:
    """OpenImageIO's pending error message (of ``source``, else the global one), never raising: the message of
    a corrupt file may quote bytes that are not UTF-8."""
    import OpenImageIO as oiio

    try:
        return (source.geterror() if source is not None else oiio.geterror()) or ""
    except Exception as exc:  # the bindings decode the message, and that may fail
        return f"an error message that cannot be shown ({type(exc).__name__})"


def _finite_json(x: object, what: str) -> None:
    """Refuse a NaN or infinity anywhere inside the JSON value ``x`` (walked without recursion)."""
    stack = [x]
    while stack:
        v = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{what} holds {v!r}")
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)


@dataclass(frozen=True)
class GIMeta:
    """Metadata of a geometry image.

    Attributes:
        resolution: working resolution ``R`` of the stored arrays.
        base_resolution: grid the mesh was sampled on; TSDF units are its pixels.
        truncation: TSDF clamp in base pixels.
        tsdf_method: ``"exact"`` or ``"edt"``.
        px_per_uv: base pixels per UV unit (one global scale for all charts).
        padding: gap between charts in base pixels.
        fill_ratio: chart area over canvas area.
        charts: placement of every chart; chart id ``k`` is ``charts[k]``.
        seams: sewn edge pairs (free-form dicts, filled by the garment layer).
        center: ``(3,)`` centre of the positions' bounding box (metres).
        scale: half the largest extent; ``(p - center) / scale`` lies in ``[-1, 1]``.
        source: where the geometry came from (a file name), informative only.
        version: format version.
    """

    resolution: int
    base_resolution: int
    truncation: float
    tsdf_method: str
    px_per_uv: float
    padding: float
    fill_ratio: float
    charts: tuple[ChartPlacement, ...]
    seams: tuple[dict, ...] = ()
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    source: str = ""
    version: int = FORMAT_VERSION

    @property
    def chart_names(self) -> list[str]:
        """Chart (panel) names, indexed by chart id."""
        return [c.name for c in self.charts]

    @property
    def layout(self) -> Layout:
        """The chart layout on the base canvas."""
        return Layout(self.base_resolution, self.px_per_uv, self.padding, self.charts, self.fill_ratio)

    def to_json(self) -> str:
        """Serialise to JSON (floats round-trip exactly)."""
        d = asdict(self)
        d["charts"] = [c.to_dict() for c in self.charts]
        d["seams"] = list(self.seams)
        d["center"] = list(self.center)
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> GIMeta:
        """Inverse of :meth:`to_json`, with every entry checked: resolutions whole numbers in
        ``1..MAX_RESOLUTION`` (``MAX_BASE_RESOLUTION``), the other numbers finite and in range, one complete
        placement per chart, seams a list of objects.

        Raises:
            ValueError: not DiffGI metadata (naming the entry), or a newer format version.
        """
        try:
            if not isinstance(text, str) or len(text) > MAX_META_CHARS:
                raise ValueError(f"the text must be a string of at most {MAX_META_CHARS} characters")
            try:
                d = json.loads(text)
            except RecursionError:
                raise ValueError("JSON nested too deeply") from None
            if not isinstance(d, dict):
                raise ValueError(f"expected a JSON object, got {_show(d)}")
        except ValueError as exc:  # json.JSONDecodeError included
            raise ValueError(f"not DiffGI metadata ({exc})") from exc
        version = d.get("version")
        if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION:
            raise ValueError(f"format version {version} is newer than this diffgi reads")
        try:
            return cls._checked(d)
        except ValueError as exc:
            raise ValueError(f"not DiffGI metadata ({exc})") from exc

    @classmethod
    def _checked(cls, d: dict) -> GIMeta:
        charts, seams, method = d.get("charts"), d.get("seams", []), d.get("tsdf_method")
        if not isinstance(charts, list) or len(charts) > MAX_CHARTS:
            raise ValueError(f"charts must be a list of at most {MAX_CHARTS} placements, got {_show(charts)}")
        if not isinstance(seams, list) or not all(isinstance(s, dict) for s in seams):
            raise ValueError(f"seams must be a list of objects, got {_show(seams)}")
        _finite_json(seams, "seams")
        if not isinstance(method, str) or method not in TSDF_METHODS:
            raise ValueError(f"tsdf_method must be one of {', '.join(TSDF_METHODS)}, got {_show(method)}")
        if not isinstance(d.get("source", ""), str):
            raise ValueError(f"source must be a string, got {_show(d.get('source'))}")
        return cls(
            resolution=int(_number(d.get("resolution"), "resolution", 1, MAX_RESOLUTION, whole=True)),
            base_resolution=int(_number(d.get("base_resolution"), "base_resolution", 1, MAX_BASE_RESOLUTION,
                                        whole=True)),
            truncation=_number(d.get("truncation"), "truncation", 1e-9, LIMIT),
            tsdf_method=method,
            px_per_uv=_number(d.get("px_per_uv"), "px_per_uv", 1e-12, 1e12),
            padding=_number(d.get("padding"), "padding", 0, LIMIT),
            fill_ratio=_number(d.get("fill_ratio"), "fill_ratio", 0, 1),
            charts=tuple(_chart(c, k) for k, c in enumerate(charts)),
            seams=tuple(seams),
            center=_numbers(d.get("center"), 3, "center"),  # type: ignore[arg-type]
            scale=_number(d.get("scale"), "scale", 1e-300, LIMIT),
            source=d.get("source", ""),
            version=int(_number(d.get("version"), "version", 0, FORMAT_VERSION, whole=True)),
        )


@dataclass
class GeometryImage:
    """A multi-chart geometry image with a continuous boundary channel.

    Attributes:
        position: ``(3, R, R)`` float32 positions in metres (defined everywhere,
            dilated into the background).
        tsdf: ``(R, R)`` float32 signed distance to the chart contours in base
            pixels, positive inside, clamped at ``meta.truncation``.
        chart: ``(R, R)`` int32 chart id where ``tsdf > 0``, ``-1`` elsewhere.
        meta: :class:`GIMeta`.
    """

    position: np.ndarray
    tsdf: np.ndarray
    chart: np.ndarray
    meta: GIMeta = field(repr=False)

    def __post_init__(self) -> None:
        self.validate()

    @property
    def resolution(self) -> int:
        """Working resolution ``R``."""
        return int(self.tsdf.shape[0])

    def validate(self) -> None:
        """Raise ``ValueError`` if shapes, dtypes or values are inconsistent."""
        r = self.tsdf.shape[0] if self.tsdf.ndim == 2 else -1
        if self.tsdf.shape != (r, r) or r <= 0:
            raise ValueError(f"tsdf must be a square (R, R) array, got {self.tsdf.shape}")
        if self.position.shape != (3, r, r):
            raise ValueError(f"position must have shape (3, {r}, {r}), got {self.position.shape}")
        if self.chart.shape != (r, r):
            raise ValueError(f"chart must have shape ({r}, {r}), got {self.chart.shape}")
        self.position = np.asarray(self.position, dtype=np.float32)
        self.tsdf = np.asarray(self.tsdf, dtype=np.float32)
        self.chart = np.asarray(self.chart, dtype=np.int32)
        if not (np.isfinite(self.position).all() and np.isfinite(self.tsdf).all()):
            raise ValueError("the geometry image holds NaN or infinite values")
        if self.meta.resolution != r:
            raise ValueError(f"metadata says resolution {self.meta.resolution}, arrays are {r}")
        if self.chart.max(initial=-1) >= len(self.meta.charts) or self.chart.min(initial=-1) < -1:
            raise ValueError("chart ids do not match the charts in the metadata")

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and chart ids of the pixels inside the charts (``tsdf > 0``).

        Returns:
            ``(points_n3, chart_n)``.
        """
        m = self.tsdf > 0
        return self.position[:, m].T.copy(), self.chart[m].copy()

    def sample(self, xy_n2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear lookup of position and TSDF at canvas points.

        Args:
            xy_n2: ``(N, 2)`` points ``(x, y)`` in pixels of this image
                (pixel ``(i, j)`` has its centre at ``(j + 0.5, i + 0.5)``).

        Returns:
            ``(position_n3, tsdf_n)``; points outside the canvas are clamped to it.
        """
        r = self.resolution
        x = np.clip(np.asarray(xy_n2[:, 0], np.float64) - 0.5, 0, r - 1)
        y = np.clip(np.asarray(xy_n2[:, 1], np.float64) - 0.5, 0, r - 1)
        j0 = np.minimum(np.floor(x).astype(np.int64), r - 2)
        i0 = np.minimum(np.floor(y).astype(np.int64), r - 2)
        fx, fy = x - j0, y - i0
        w = [(1 - fy) * (1 - fx), (1 - fy) * fx, fy * (1 - fx), fy * fx]
        idx = [(i0, j0), (i0, j0 + 1), (i0 + 1, j0), (i0 + 1, j0 + 1)]
        pos = sum(wk[:, None] * self.position[:, i, j].T for wk, (i, j) in zip(w, idx, strict=True))
        tsdf = sum(wk * self.tsdf[i, j] for wk, (i, j) in zip(w, idx, strict=True))
        return pos, tsdf

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write a float EXR atomically (zip compression)."""
        import OpenImageIO as oiio

        r = self.resolution
        data = np.concatenate(
            [self.position.transpose(1, 2, 0), self.tsdf[..., None], self.chart[..., None].astype(np.float32)],
            axis=2,
        )
        spec = oiio.ImageSpec(r, r, len(CHANNELS), oiio.FLOAT)
        spec.channelnames = CHANNELS
        spec.attribute("compression", "zip")
        spec.attribute(META_ATTRIBUTE, self.meta.to_json())
        write_image(path, data.astype(np.float32), spec)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GeometryImage:
        """Read a geometry image written by :meth:`save`.

        The header is checked before any pixel is read: a square image of at most ``MAX_RESOLUTION`` pixels a
        side, the channels ``CHANNELS`` (each once, at most ``MAX_CHANNELS`` in all), and metadata that
        :meth:`GIMeta.from_json` accepts and whose resolution matches the image.

        Raises:
            FileNotFoundError: no such file.
            ValueError: the file is not a readable DiffGI geometry image (the message names the file and what
                is wrong); OpenImageIO's errors are reported this way too.
        """
        import OpenImageIO as oiio

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such geometry image")
        try:
            inp = oiio.ImageInput.open(str(path))
        except Exception as exc:  # OpenImageIO's bindings may raise anything; it is the file's fault
            raise ValueError(f"{path}: not a readable image ({exc})") from exc
        if inp is None:
            raise ValueError(f"{path}: not a readable image ({_oiio_error()})")
        try:
            try:
                spec = inp.spec()
                width, height, depth, n = spec.width, spec.height, spec.depth, spec.nchannels
                names, deep = list(spec.channelnames), spec.deep
                meta_text = spec.getattribute(META_ATTRIBUTE)
            except Exception as exc:
                raise ValueError(f"{path}: cannot read the image header ({exc})") from exc
            missing = [c for c in CHANNELS if c not in names]
            if missing or not isinstance(meta_text, str):
                what = f"channels {', '.join(missing)}" if missing else f"the '{META_ATTRIBUTE}' attribute"
                raise ValueError(f"{path}: not a DiffGI geometry image (it lacks {what})")
            if len(set(names)) != len(names) or n != len(names) or n > MAX_CHANNELS or deep or depth != 1:
                raise ValueError(f"{path}: not a DiffGI geometry image ({n} channels {', '.join(names)[:80]}"
                                 f"{', deep' if deep else ''}; expected {', '.join(CHANNELS)}, each once)")
            if width != height or not 1 <= width <= MAX_RESOLUTION:
                raise ValueError(f"{path}: the image is {width} x {height} pixels; a geometry image is square, "
                                 f"at most {MAX_RESOLUTION} x {MAX_RESOLUTION}")
            try:
                meta = GIMeta.from_json(meta_text)
            except ValueError as exc:
                raise ValueError(f"{path}: {exc}") from exc
            if meta.resolution != width:
                raise ValueError(f"{path}: metadata says resolution {meta.resolution}, the image is {width} pixels")
            try:
                pixels = inp.read_image(format=oiio.FLOAT)
                error = _oiio_error(inp) if pixels is None or inp.has_error else ""
            except Exception as exc:
                pixels, error = None, str(exc)
        finally:
            inp.close()
        if pixels is None or error:
            raise ValueError(f"{path}: cannot read pixels ({error or _oiio_error() or 'truncated file?'})")
        try:
            pixels = np.asarray(pixels, dtype=np.float32).reshape(height, width, n)
        except ValueError as exc:
            raise ValueError(f"{path}: the pixels do not fill {width} x {height} x {n} ({exc})") from exc
        ch = {name: pixels[..., i] for i, name in enumerate(names)}
        chart = ch["chart"]
        if not (np.isfinite(chart).all() and chart.min() >= -1.5 and chart.max() < len(meta.charts) - 0.5):
            raise ValueError(f"{path}: chart ids are not all -1 or one of the {len(meta.charts)} charts")
        try:
            return cls(
                position=np.stack([ch["P.X"], ch["P.Y"], ch["P.Z"]]),
                tsdf=ch["tsdf"],
                chart=np.rint(chart).astype(np.int32),
                meta=meta,
            )
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc

"""The DiffGI geometry image: position map, 2D TSDF, chart ids and metadata.

On disk a geometry image is a float EXR (through OpenImageIO) with channels
``P.X P.Y P.Z tsdf chart`` and its metadata as JSON in the string attribute
``diffgi:meta``.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from diffgi.charts import ChartPlacement, Layout
from diffgi.image_io import write_image

CHANNELS = ("P.X", "P.Y", "P.Z", "tsdf", "chart")
META_ATTRIBUTE = "diffgi:meta"
FORMAT_VERSION = 1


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
        """Inverse of :meth:`to_json`.

        Raises:
            ValueError: not DiffGI metadata, or a newer format version.
        """
        try:
            d = json.loads(text)
            if int(d["version"]) > FORMAT_VERSION:
                raise ValueError(f"format version {d['version']} is newer than this diffgi reads")
            return cls(
                resolution=int(d["resolution"]),
                base_resolution=int(d["base_resolution"]),
                truncation=float(d["truncation"]),
                tsdf_method=str(d["tsdf_method"]),
                px_per_uv=float(d["px_per_uv"]),
                padding=float(d["padding"]),
                fill_ratio=float(d["fill_ratio"]),
                charts=tuple(ChartPlacement.from_dict(c) for c in d["charts"]),
                seams=tuple(d.get("seams", ())),
                center=tuple(float(x) for x in d["center"]),  # type: ignore[arg-type]
                scale=float(d["scale"]),
                source=str(d.get("source", "")),
                version=int(d["version"]),
            )
        except (KeyError, TypeError, json.JSONDecodeError) as exc:
            raise ValueError(f"not DiffGI metadata ({exc})") from exc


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

        Raises:
            FileNotFoundError: no such file.
            ValueError: the file is not a DiffGI geometry image.
        """
        import OpenImageIO as oiio

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such geometry image")
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise ValueError(f"{path}: not a readable image ({oiio.geterror()})")
        try:
            spec = inp.spec()
            names = list(spec.channelnames)
            meta_text = spec.getattribute(META_ATTRIBUTE)
            missing = [c for c in CHANNELS if c not in names]
            if missing or not isinstance(meta_text, str):
                what = f"channels {', '.join(missing)}" if missing else f"the '{META_ATTRIBUTE}' attribute"
                raise ValueError(f"{path}: not a DiffGI geometry image (it lacks {what})")
            pixels = inp.read_image(format=oiio.FLOAT)
        finally:
            inp.close()
        if pixels is None:
            raise ValueError(f"{path}: cannot read pixels ({oiio.geterror()})")
        pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, len(names))
        try:
            meta = GIMeta.from_json(meta_text)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
        ch = {n: pixels[..., i] for i, n in enumerate(names)}
        try:
            return cls(
                position=np.stack([ch["P.X"], ch["P.Y"], ch["P.Z"]]),
                tsdf=ch["tsdf"],
                chart=np.rint(ch["chart"]).astype(np.int32),
                meta=meta,
            )
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc

"""GeometryImage validation and EXR round trips."""

from __future__ import annotations

import dataclasses

import numpy as np
import OpenImageIO as oiio
import pytest

from diffgi.charts import ChartPlacement
from diffgi.geometry_image import GeometryImage, GIMeta


def _gi(r=64, seams=()):
    rng = np.random.default_rng(0)
    meta = GIMeta(
        resolution=r,
        base_resolution=4 * r,
        truncation=15.0,
        tsdf_method="exact",
        px_per_uv=3.1415926535,
        padding=16.0,
        fill_ratio=0.123456789,
        charts=(ChartPlacement("front", (0.1, -2.5), (30.0, 60.25), 0, (8.0, 9.5)),
                ChartPlacement("back ünïcode", (0.0, 0.0), (1.0, 2.0), 3, (100.0, 4.0))),
        seams=seams,
        center=(0.1, 1.2, -0.3),
        scale=0.7,
        source="skirt.obj",
    )
    chart = rng.integers(-1, 2, size=(r, r)).astype(np.int32)
    return GeometryImage(rng.normal(size=(3, r, r)).astype(np.float32),
                         rng.uniform(-15, 15, size=(r, r)).astype(np.float32), chart, meta)


def test_exr_round_trip_is_exact(tmp_path):
    seams = ({"a": ["front", 2], "b": ["back ünïcode", 0], "flip": True},)
    gi = _gi(seams=seams)
    path = tmp_path / "gi.exr"
    gi.save(path)
    back = GeometryImage.load(path)
    assert np.array_equal(back.position, gi.position)
    assert np.array_equal(back.tsdf, gi.tsdf)
    assert np.array_equal(back.chart, gi.chart)
    assert back.meta == gi.meta
    assert back.meta.chart_names == ["front", "back ünïcode"]


def test_meta_json_round_trip():
    meta = _gi().meta
    assert GIMeta.from_json(meta.to_json()) == meta
    with pytest.raises(ValueError, match="not DiffGI metadata"):
        GIMeta.from_json('{"resolution": 3}')
    newer = meta.to_json().replace('"version": 1', '"version": 99')
    with pytest.raises(ValueError, match="newer"):
        GIMeta.from_json(newer)


def test_validation_errors():
    gi = _gi()
    with pytest.raises(ValueError, match="NaN"):
        GeometryImage(np.full_like(gi.position, np.nan), gi.tsdf, gi.chart, gi.meta)
    with pytest.raises(ValueError, match="position must have shape"):
        GeometryImage(gi.position[:, :10], gi.tsdf, gi.chart, gi.meta)
    with pytest.raises(ValueError, match="chart ids"):
        GeometryImage(gi.position, gi.tsdf, gi.chart + 5, gi.meta)
    with pytest.raises(ValueError, match="metadata says resolution"):
        GeometryImage(gi.position, gi.tsdf, gi.chart, dataclasses.replace(gi.meta, resolution=32))


def _write_plain_exr(path, channels=("R", "G", "B")):
    spec = oiio.ImageSpec(8, 8, len(channels), oiio.FLOAT)
    spec.channelnames = channels
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.zeros((8, 8, len(channels)), np.float32))
    out.close()


def test_loading_what_is_not_a_geometry_image(tmp_path):
    with pytest.raises(FileNotFoundError):
        GeometryImage.load(tmp_path / "missing.exr")
    plain = tmp_path / "plain.exr"
    _write_plain_exr(plain)
    with pytest.raises(ValueError, match="not a DiffGI geometry image"):
        GeometryImage.load(plain)
    no_meta = tmp_path / "nometa.exr"
    _write_plain_exr(no_meta, ("P.X", "P.Y", "P.Z", "tsdf", "chart"))
    with pytest.raises(ValueError, match="diffgi:meta"):
        GeometryImage.load(no_meta)
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"this is not an image")
    with pytest.raises(ValueError, match="not a readable image"):
        GeometryImage.load(junk)


def test_failed_write_leaves_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "gi.exr"
    gi = _gi()
    gi.save(path)
    before = path.read_bytes()

    def broken(self, *args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(oiio.ImageOutput, "write_image", broken)
    with pytest.raises(OSError, match="disk full"):
        _gi(r=32).save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gi.exr"]


def test_save_into_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        _gi().save(tmp_path / "nope" / "gi.exr")


def test_bilinear_sample_hits_pixel_centres():
    gi = _gi(r=32)
    xy = np.array([[3.5, 7.5], [4.0, 7.5]])
    pos, tsdf = gi.sample(xy)
    assert np.allclose(pos[0], gi.position[:, 7, 3]) and tsdf[0] == pytest.approx(gi.tsdf[7, 3])
    assert np.allclose(pos[1], 0.5 * (gi.position[:, 7, 3] + gi.position[:, 7, 4]), atol=1e-6)

"""Malformed geometry-image EXRs: ``GeometryImage.load`` returns a valid image or raises the project's own errors
(ValueError, FileNotFoundError, OSError) naming the file, and refuses huge images before reading their pixels."""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from json_mutation import mutate_json, mutation_ops, setter

from diffgi import geometry_image
from diffgi.charts import ChartPlacement
from diffgi.geometry_image import CHANNELS, META_ATTRIBUTE, GeometryImage, GIMeta

CLEAN = (ValueError, FileNotFoundError, OSError)
R = 16


def _gi(r: int = R) -> GeometryImage:
    rng = np.random.default_rng(0)
    meta = GIMeta(resolution=r, base_resolution=4 * r, truncation=15.0, tsdf_method="exact", px_per_uv=3.5,
                  padding=16.0, fill_ratio=0.25,
                  charts=(ChartPlacement("front", (0.1, -2.5), (30.0, 60.25), 0, (8.0, 9.5)),
                          ChartPlacement("back", (0.0, 0.0), (1.0, 2.0), 3, (100.0, 4.0))),
                  seams=({"a": ["front", 2, 0.0, 1.0], "b": ["back", 0, 0.0, 1.0], "reverse": True},),
                  center=(0.1, 1.2, -0.3), scale=0.7, source="skirt.obj")
    return GeometryImage(rng.normal(size=(3, r, r)).astype(np.float32),
                         rng.uniform(-15, 15, size=(r, r)).astype(np.float32),
                         rng.integers(-1, 2, size=(r, r)).astype(np.int32), meta)


GI = _gi()
META = json.loads(GI.meta.to_json())


def _write(path: Path, meta: object = None, channels=CHANNELS, pixels: np.ndarray | None = None) -> Path:
    """An EXR like :meth:`GeometryImage.save` writes, with the given metadata (a dict, or a raw attribute value),
    channel names and pixels."""
    if pixels is None:
        pixels = np.concatenate([GI.position.transpose(1, 2, 0), GI.tsdf[..., None],
                                 GI.chart[..., None].astype(np.float32)], axis=2)
    h, w, n = pixels.shape
    spec = oiio.ImageSpec(w, h, n, oiio.FLOAT)
    spec.channelnames = tuple(channels)
    meta = META if meta is None else meta
    if meta is not False:
        spec.attribute(META_ATTRIBUTE, json.dumps(meta) if isinstance(meta, (dict, list)) else meta)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(np.ascontiguousarray(pixels, dtype=np.float32))
    out.close()
    return path


def _set(*path_value):
    return setter(path_value[:-1], path_value[-1])


META_CASES = [
    ("resolution a string", _set("resolution", "16"), "resolution must be a whole number in [1, 4096]"),
    ("resolution 1e400", _set("resolution", float("inf")), "resolution must be a whole number"),
    ("resolution huge int", _set("resolution", 2**70), "resolution must be a whole number in [1, 4096]"),
    ("resolution 16384", _set("resolution", 16384), "resolution must be a whole number in [1, 4096], got 16384"),
    ("resolution zero", _set("resolution", 0), "resolution must be a whole number"),
    ("resolution mismatch", _set("resolution", 32), "metadata says resolution 32, the image is 16 pixels"),
    ("base resolution float", _set("base_resolution", 64.5), "base_resolution must be a whole number"),
    ("truncation nan", _set("truncation", float("nan")), "truncation must be a finite number"),
    ("truncation zero", _set("truncation", 0), "truncation must be a finite number in"),
    ("px_per_uv inf", _set("px_per_uv", float("inf")), "px_per_uv must be a finite number"),
    ("padding negative", _set("padding", -1), "padding must be a finite number in [0,"),
    ("fill ratio 2", _set("fill_ratio", 2), "fill_ratio must be a finite number in [0, 1]"),
    ("scale inf", _set("scale", float("inf")), "scale must be a finite number"),
    ("scale zero", _set("scale", 0), "scale must be a finite number"),
    ("center short", _set("center", [0, 1]), "center must be a list of 3 numbers"),
    ("center nan", _set("center", 1, float("nan")), "center must be a finite number"),
    ("center huge int", _set("center", 1, 10**400), "center must be a finite number in"),
    ("charts null", _set("charts", None), "charts must be a list"),
    ("chart short list", _set("charts", 0, "uv_min", [0.1]), "chart 0 uv_min must be a list of 2 numbers"),
    ("chart nan", _set("charts", 1, "offset", 0, float("nan")), "chart 1 offset must be a finite number"),
    ("chart rotation", _set("charts", 1, "rotation", 7), "chart 1 rotation must be a whole number in [0, 3]"),
    ("chart no name", _set("charts", 0, "name", None), 'chart 0 must be an object with a "name" string'),
    ("chart a list", _set("charts", 0, [1, 2]), "chart 0 must be an object"),
    ("chart uv box inverted", _set("charts", 0, "uv_max", [0.0, 0.0]), "chart 0: uv_min [0.1, -2.5] lies beyond"),
    ("too few charts", lambda d: d["charts"].pop(), "chart ids are not all -1 or one of the 1 charts"),
    ("seams not objects", _set("seams", [1]), "seams must be a list of objects"),
    ("seams nan", _set("seams", 0, "a", 2, float("nan")), "seams holds nan"),
    ("tsdf method", _set("tsdf_method", "guess"), "tsdf_method must be one of exact, edt"),
    ("source a number", _set("source", 3), "source must be a string"),
    ("version a string", _set("version", "x"), "version must be a whole number"),
    ("version 1e400", _set("version", float("inf")), "version must be a whole number"),
    ("version newer", _set("version", 2**70), "format version 1180591620717411303424 is newer"),
    ("no version", lambda d: d.pop("version"), "version must be a whole number"),
]


@pytest.mark.parametrize(("mutate", "msg"), [c[1:] for c in META_CASES], ids=[c[0] for c in META_CASES])
def test_malformed_metadata_is_refused_naming_the_file_and_entry(tmp_path, mutate, msg):
    d = copy.deepcopy(META)
    mutate(d)
    path = _write(tmp_path / "bad.exr", d)
    with pytest.raises(ValueError) as info:
        GeometryImage.load(path)
    assert str(info.value).startswith(f"{path}: ") and msg in str(info.value)


@pytest.mark.parametrize(
    ("meta", "msg"),
    [
        ("{not json", "not DiffGI metadata (Expecting property name"),
        ("[" * 100_000 + "]" * 100_000, "not DiffGI metadata (JSON nested too deeply)"),
        ("[1, 2]", "not DiffGI metadata (expected a JSON object"),
        ('{"resolution": ' + "9" * 5000 + "}", "not DiffGI metadata (Exceeds the limit"),
        (False, "lacks the 'diffgi:meta' attribute"),
        (3, "lacks the 'diffgi:meta' attribute"),
    ],
    ids=["not JSON", "nested 100000 deep", "a list", "5000 digits", "no attribute", "an int attribute"],
)
def test_unparseable_metadata_is_refused(tmp_path, meta, msg):
    path = _write(tmp_path / "bad.exr", meta)
    with pytest.raises(ValueError, match="bad.exr") as info:
        GeometryImage.load(path)
    assert msg in str(info.value)


def _pixels(**change) -> np.ndarray:
    px = np.concatenate([GI.position.transpose(1, 2, 0), GI.tsdf[..., None], GI.chart[..., None]], axis=2)
    for k, v in change.items():
        px[3, 4, CHANNELS.index(k.replace("_", "."))] = v
    return px.astype(np.float32)


@pytest.mark.parametrize(
    ("channels", "pixels", "msg"),
    [
        (("P.X", "P.X", "P.Z", "tsdf", "chart"), None, "it lacks channels P.Y"),
        ((*CHANNELS, *"abcd"), np.zeros((R, R, 9)), "9 channels"),
        (CHANNELS, np.zeros((R, 2 * R, 5)), "the image is 32 x 16 pixels; a geometry image is square"),
        (CHANNELS, _pixels(chart=float("nan")), "chart ids are not all -1 or one of the 2 charts"),
        (CHANNELS, _pixels(chart=5), "chart ids are not all -1 or one of the 2 charts"),
        (CHANNELS, _pixels(chart=1e30), "chart ids are not all"),
        (CHANNELS, _pixels(P_Y=float("inf")), "the geometry image holds NaN or infinite values"),
        (CHANNELS, _pixels(tsdf=float("nan")), "the geometry image holds NaN or infinite values"),
    ],
    ids=["duplicate channel", "too many channels", "not square", "chart nan",
         "chart id too big", "chart id huge", "position inf", "tsdf nan"],
)
def test_malformed_images_are_refused(tmp_path, channels, pixels, msg):
    path = _write(tmp_path / "bad.exr", None, channels, pixels)
    with pytest.raises(ValueError, match="bad.exr") as info:
        GeometryImage.load(path)
    assert msg in str(info.value)


def test_an_extra_channel_is_ignored(tmp_path):
    px = np.concatenate([_pixels(), np.full((R, R, 1), 7.0, np.float32)], axis=2)
    gi = GeometryImage.load(_write(tmp_path / "extra.exr", None, (*CHANNELS, "mask"), px))
    assert np.array_equal(gi.position, GI.position) and np.array_equal(gi.chart, GI.chart) and gi.meta == GI.meta


def test_truncated_and_corrupt_files_are_refused(tmp_path):
    path = GI.save(tmp_path / "gi.exr") or tmp_path / "gi.exr"
    data = path.read_bytes()
    assert GeometryImage.load(path).meta == GI.meta
    for name, cut in (("half.exr", data[: len(data) // 2]), ("header.exr", data[:200]), ("empty.exr", b"")):
        (tmp_path / name).write_bytes(cut)
        with pytest.raises(ValueError, match=name):
            GeometryImage.load(tmp_path / name)
    flipped = bytearray(_write(tmp_path / "flipped.exr").read_bytes())
    flipped[255] = 191  # in an attribute name: OpenImageIO's message then quotes bytes that are not UTF-8
    (tmp_path / "flipped.exr").write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match="flipped.exr: not a readable image"):
        GeometryImage.load(tmp_path / "flipped.exr")


class _NoPixels:
    """Patched over ``ImageInput.read_image``: fails the test if any pixel is read."""

    calls = 0

    def __call__(self, *args, **kwargs):
        _NoPixels.calls += 1
        raise AssertionError("pixels were read")


def test_a_huge_resolution_is_refused_before_reading_pixels(tmp_path, monkeypatch):
    monkeypatch.setattr(oiio.ImageInput, "read_image", _NoPixels())
    claim = dict(META, resolution=16384, base_resolution=16384)
    with pytest.raises(ValueError, match="claims.exr: not DiffGI metadata .resolution must be a whole number in "
                                         r"\[1, 4096\], got 16384"):
        GeometryImage.load(_write(tmp_path / "claims.exr", claim))
    _write(tmp_path / "gi.exr")
    monkeypatch.setattr(geometry_image, "MAX_RESOLUTION", R // 2)  # the pixel-size cap, lowered to this image's
    with pytest.raises(ValueError, match=f"gi.exr: the image is {R} x {R} pixels; a geometry image is square, at "
                                         f"most {R // 2} x {R // 2}"):
        GeometryImage.load(tmp_path / "gi.exr")
    assert _NoPixels.calls == 0


def test_openimageio_errors_become_value_errors(tmp_path, monkeypatch):
    path = _write(tmp_path / "gi.exr")

    def broken(*args, **kwargs):
        raise RuntimeError("decompression failed")

    monkeypatch.setattr(oiio.ImageInput, "read_image", broken)
    with pytest.raises(ValueError, match=r"gi.exr: cannot read pixels \(decompression failed\)"):
        GeometryImage.load(path)
    monkeypatch.setattr(oiio.ImageInput, "read_image", lambda *a, **k: None)
    with pytest.raises(ValueError, match="gi.exr: cannot read pixels"):
        GeometryImage.load(path)
    monkeypatch.setattr(oiio.ImageInput, "open", broken)
    with pytest.raises(ValueError, match=r"gi.exr: not a readable image \(decompression failed\)"):
        GeometryImage.load(path)


# -- metadata, spec and byte mutations -----------------------------------------------------------------------
KEYS = ["resolution", "charts", "uv_min", "offset", "rotation", "name", "seams", "center", "scale", "version"]
LEAVES = (st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.sampled_from([16, 64, 16384, 2**63, 10**30])
          | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=6)
          | st.sampled_from(["exact", "edt", "front"]))
OPS = mutation_ops(KEYS, LEAVES)


def _assert_sound(gi: GeometryImage) -> None:
    m = gi.meta
    gi.validate()
    assert 1 <= m.resolution == gi.resolution <= geometry_image.MAX_RESOLUTION and m.tsdf_method in ("exact", "edt")
    nums = [m.truncation, m.px_per_uv, m.padding, m.fill_ratio, m.scale, *m.center]
    nums += [x for c in m.charts for x in (*c.uv_min, *c.uv_max, *c.offset)]
    assert all(isinstance(x, float) and math.isfinite(x) for x in nums)
    assert all(isinstance(c.rotation, int) and 0 <= c.rotation <= 3 for c in m.charts)
    assert gi.chart.min() >= -1 and gi.chart.max() < len(m.charts)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=OPS, rng=st.randoms(use_true_random=True))
def test_mutated_metadata_loads_as_a_valid_image_or_fails_cleanly(ops, rng):
    meta = mutate_json(copy.deepcopy(META), ops, rng)
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp) / "mutated.exr", meta)
        try:
            gi = GeometryImage.load(path)
        except CLEAN as exc:
            assert str(path) in str(exc)
            return
    _assert_sound(gi)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(channels=st.none() | st.lists(st.sampled_from([*CHANNELS, "x", "R"]), min_size=5, max_size=7),
       flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=4))
def test_other_channels_and_flipped_bytes_load_as_a_valid_image_or_fail_cleanly(channels, flips):
    with tempfile.TemporaryDirectory() as tmp:
        if channels is None:
            path = _write(Path(tmp) / "mutated.exr")
        else:  # other channel names: some missing, some repeated, extra ones
            path = _write(Path(tmp) / "mutated.exr", None, channels, np.zeros((R, R, len(channels)), np.float32))
        data = bytearray(path.read_bytes())
        for i, b in flips:
            data[i % len(data)] = b
        path.write_bytes(bytes(data))
        try:
            gi = GeometryImage.load(path)
        except CLEAN as exc:
            assert str(path) in str(exc)
            return
    _assert_sound(gi)

"""The garment regions: where the cloth of a class lies, and how a surface fits them."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi.garment_regions import FIT_MISSED, FIT_OUTSIDE, REGIONS, GarmentRegions, surface_samples


def _sheet(x0: float, x1: float, y0: float, y1: float, z: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A flat ``n x n`` grid of triangles over ``[x0, x1] x [y0, y1]`` at depth ``z`` (metres)."""
    xs, ys = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n), indexing="ij")
    verts = np.stack([xs.ravel(), ys.ravel(), np.full(n * n, z)], axis=1)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel(), i[:-1, 1:].ravel()
    return verts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _points(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return surface_samples(verts, faces)[0]


@pytest.fixture(scope="module")
def regions() -> GarmentRegions:
    # "skirt": sheets over the hips at a few depths; "tee": sheets over the chest
    skirt = [_points(*_sheet(-0.2, 0.2, 0.6, 0.9, z)) for z in (0.10, 0.11, 0.12)]
    tee = [_points(*_sheet(-0.25, 0.25, 1.1, 1.5, z)) for z in (0.10, 0.12)]
    return GarmentRegions.build([("skirt", p) for p in skirt] + [("tee", p) for p in tee])


def test_a_surface_where_its_class_lies_fits_and_one_astray_does_not(regions):
    assert sorted(regions.classes) == ["skirt", "tee"] and regions.voxel == 0.05
    fit = regions.fit("skirt", *_sheet(-0.2, 0.2, 0.6, 0.9, 0.11))
    assert fit.fits and fit.outside == 0.0 and fit.missed == 0.0
    assert fit.to_dict() == {"label": "skirt", "outside": 0.0, "missed": 0.0, "fits": True}
    chest = regions.fit("skirt", *_sheet(-0.25, 0.25, 1.1, 1.5, 0.11))  # a tee's place, not a skirt's
    assert not chest.fits and chest.outside > 0.9 and chest.missed > 0.9
    half = regions.fit("skirt", *_sheet(-0.2, 0.0, 0.6, 0.9, 0.11))  # half the skirt: inside, but its core missed
    assert half.outside <= FIT_OUTSIDE and half.missed > FIT_MISSED and not half.fits
    v, f = _sheet(-0.2, 0.2, 0.6, 0.9, 0.11)
    flung = np.concatenate([v, v + [0.0, 0.0, 0.6]]), np.concatenate([f, f + len(v)])  # a copy 60 cm out front
    fl = regions.fit("skirt", *flung)
    assert fl.missed == 0.0 and fl.outside == pytest.approx(0.5, abs=0.02) and not fl.fits
    assert regions.best_fit(*_sheet(-0.25, 0.25, 1.1, 1.5, 0.11)).label == "tee"


def test_regions_round_trip_and_bad_input_is_named(regions, tmp_path):
    path = regions.save(tmp_path)
    assert path == tmp_path / REGIONS and [p.name for p in tmp_path.iterdir()] == [REGIONS]
    back = GarmentRegions.load(tmp_path)
    assert back.origin == regions.origin and back.voxel == regions.voxel
    for k, v in regions.classes.items():
        assert np.allclose(back.classes[k], v, atol=0.005)  # stored as whole percent
    assert GarmentRegions.load(tmp_path / "none") is None
    with pytest.raises(KeyError, match="no regions for class 'coat'; known: skirt, tee"):
        regions.fit("coat", *_sheet(0, 1, 0, 1, 0))
    v, f = _sheet(0, 1, 0, 1, 0)
    with pytest.raises(ValueError, match="no area"):
        regions.fit("skirt", np.zeros_like(v), f)
    with pytest.raises(ValueError, match="no garments"):
        GarmentRegions.build([])
    (tmp_path / REGIONS).write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="not a garment-regions file.*panel_atlas"):
        GarmentRegions.load(tmp_path)

"""Physics refinement warm-started from a learned drape (the physics extra)."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("newton")
pytest.importorskip("warp")

from diffgi.garment import templates as T  # noqa: E402
from diffgi.garment.body import mannequin  # noqa: E402
from diffgi.garment.drape import DrapeError, DrapeSettings, drape  # noqa: E402
from diffgi.garment.refine import refine, warm_start  # noqa: E402

os.environ.setdefault("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
COARSE = DrapeSettings(max_area_cm2=15.0, spacing_cm=4.0, settle_frames=60)


@pytest.fixture(scope="module")
def skirt_drape():
    body = mannequin(kind="dress_form")  # the skirt settles on it within the coarse schedule
    pattern = T.make("skirt")
    return pattern, body, drape(pattern, body, COARSE)


def test_warm_start_reads_the_learned_positions_by_pattern_point(skirt_drape):
    pattern, body, physics = skirt_drape
    learned = physics.to_uvmesh()  # a perfect "learned" drape: the same cloth, the same UVs
    start = warm_start(pattern, learned, COARSE)
    assert np.abs(start - physics.verts_v3).max() < 1e-9
    # a finer cloth mesh reads points inside the learned triangles: on the learned surface
    fine = warm_start(pattern, learned, replace(COARSE, max_area_cm2=6.0, spacing_cm=2.0))
    from scipy.spatial import cKDTree

    assert cKDTree(physics.verts_v3).query(fine)[0].max() < 0.04
    with pytest.raises(ValueError, match="no panel 'front'"):
        warm_start(pattern, replace(learned, group_names=["a", "b"]), COARSE)


def test_refine_from_a_rough_learned_drape_settles_sooner_than_a_fresh_drape(skirt_drape):
    pattern, body, physics = skirt_drape
    rng = np.random.default_rng(0)
    rough = replace(physics.to_uvmesh(), verts_v3=physics.verts_v3 + rng.normal(0, 0.005, physics.verts_v3.shape))
    seen = []
    result = refine(pattern, body, rough, replace(COARSE, sew_frames=10, ramp_frames=10),
                    progress=lambda f: seen.append(f))
    assert result.seam_gap.mean() < 0.005 and seen and seen[-1] <= 1.0
    assert result.stats["frames"] < physics.stats["frames"]
    assert np.linalg.norm(result.verts_v3 - physics.verts_v3, axis=1).mean() < 0.03  # settles near where it began
    with pytest.raises(DrapeError, match="cancelled"):
        refine(pattern, body, rough, COARSE, progress=lambda f: False)

"""A drape's positions meshed on its plan and finished: what is added before and after the seam gaps are measured."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import tiny_drape_pipeline

from diffgi.drape_mesh import FinishSteps, coarse_moved, finished_mesh
from diffgi.finish_offset import carried, finish_offset, upsampled
from diffgi.garment import templates
from diffgi.plan_ahead import downsample, prepare


@pytest.fixture(scope="module")
def drape():
    pipe = tiny_drape_pipeline(frame_scale=0.1)
    tee = templates.make("tee", design=templates.Design())
    result = pipe(tee, seed=1, collide=False)
    full = prepare(tee, result.layout, result.gi.meta, result.gi.tsdf, result.gi.chart, True, 1e-4, 4, False)
    coarse = prepare(tee, result.layout, result.gi.meta, result.gi.tsdf, result.gi.chart, True, 1e-4, 4, False,
                     resolution=result.gi.meta.resolution // 2)
    return result.gi.position, full, coarse


def test_positions_are_meshed_on_the_plan_with_what_is_carried_added(drape):
    position, full, coarse = drape
    timings: dict[str, float] = {}
    plain = finished_mesh(full, position, FinishSteps(0, 0, 1), None, 0.0, timings)
    flat = position.reshape(3, -1).T.astype(np.float64)
    np.testing.assert_allclose(plain.mesh.verts_v3, full.plan.blend @ flat, atol=1e-9)
    assert plain.offset is None and plain.pushed == 0 and "weld" in timings and len(plain.seam_gap) > 0
    at_coarse = finished_mesh(coarse, position, FinishSteps(0, 0, 1), None, 0.0, {})  # averaged down to its plan
    np.testing.assert_allclose(at_coarse.mesh.verts_v3,
                               coarse.plan.blend @ downsample(position, coarse.resolution).reshape(3, -1).T, atol=1e-6)
    lift = np.zeros((3, coarse.resolution, coarse.resolution))
    lift[1] = 0.01
    raised = finished_mesh(full, position, FinishSteps(0, 0, 1), None, 0.0, {}, carry_3rr=lift)
    np.testing.assert_allclose(raised.mesh.verts_v3 - plain.mesh.verts_v3,
                               full.plan.blend @ carried(lift, full.resolution).reshape(3, -1).T, atol=1e-7)
    np.testing.assert_allclose(raised.seam_gap, plain.seam_gap, atol=1e-6)  # a uniform lift opens no seam


def test_a_coarse_finish_is_added_after_the_seam_gaps_and_counted_in_the_offset(drape):
    position, full, coarse = drape
    steps = FinishSteps(2, 3, 1)
    moved = coarse_moved(coarse, position, full.resolution, steps, None, 0.0, {}, None)
    assert moved.shape == (full.resolution ** 2, 3) and np.abs(moved).max() > 0
    before = coarse.plan.blend @ downsample(position, coarse.resolution).reshape(3, -1).T.astype(np.float64)
    after, _ = coarse.finish(before, 2, 3, 1)
    want = upsampled(finish_offset(coarse.plan.blend, before, after, coarse.resolution), full.resolution)
    np.testing.assert_allclose(moved, want.reshape(3, -1).T, atol=1e-9)
    plain = finished_mesh(full, position, FinishSteps(0, 0, 1), None, 0.0, {})
    done = finished_mesh(full, position, FinishSteps(0, 0, 1), None, 0.0, {}, moved_p3=moved, keep_offset=True)
    flat = position.reshape(3, -1).T.astype(np.float64)
    np.testing.assert_allclose(done.mesh.verts_v3, full.plan.blend @ (flat + moved), atol=1e-9)
    np.testing.assert_array_equal(done.seam_gap, plain.seam_gap)  # measured before the coarse finish is added
    np.testing.assert_allclose(done.offset, finish_offset(full.plan.blend, plain.mesh.verts_v3, done.mesh.verts_v3,
                                                          full.resolution), atol=1e-9)
    called = []
    finished_mesh(full, position, FinishSteps(0, 0, 1), None, 0.0, {}, meshed=lambda: called.append(1))
    assert called == [1]

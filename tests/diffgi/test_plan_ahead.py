"""The pattern's half of a drape made ahead on a thread, and the mesh extracted at a coarser resolution."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest
from helpers import tiny_drape_pipeline

from diffgi.garment import templates
from diffgi.garment.layout import chart_map, pattern_layout, pattern_tsdf, seams_meta
from diffgi.geometry_image import GeometryImage
from diffgi.mesh_plan import mesh_plan
from diffgi.metrics import boundary_edges
from diffgi.plan_ahead import PlanAhead, downsample, prepare


@pytest.fixture(scope="module")
def drape_pipe():
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def tee():
    return templates.make("tee")


def test_a_key_is_made_once_and_a_failure_is_not_kept():
    ahead: PlanAhead[int] = PlanAhead(size=2)
    calls: list[str] = []
    gate = threading.Event()

    def make(name: str, fail: bool = False):
        def run():
            gate.wait(5)
            calls.append(name)
            if fail:
                raise ValueError(f"{name} failed")
            return len(calls)
        return run

    job = ahead.start("a", make("a"))
    assert ahead.start("a", make("a again")) is job  # started, not yet done: the same job
    gate.set()
    assert ahead.result("a", job) == 1 and ahead.result("a", ahead.start("a", make("a again"))) == 1
    bad = ahead.start("b", make("b", fail=True))
    with pytest.raises(ValueError, match="b failed"):
        ahead.result("b", bad)
    retried = ahead.start("b", make("b again"))
    assert retried is not bad and ahead.result("b", retried) == 3
    ahead.start("c", make("c"))  # a third key drops the oldest
    assert len(ahead) == 2 and ahead.result("d", ahead.start("a", make("a made anew"))) == 5
    assert calls == ["a", "b", "b again", "c", "a made anew"]


def test_more_work_on_a_job_runs_after_the_jobs_started_before_it():
    ahead: PlanAhead[str] = PlanAhead()
    gate, done = threading.Event(), []
    first = ahead.start("a", lambda: gate.wait(5) and "a")
    ahead.then(first, lambda made: done.append(f"after {made}"))
    second = ahead.start("b", lambda: done.append("b") or "b")
    bad = ahead.start("c", lambda: 1 / 0)
    ahead.then(bad, lambda made: done.append("never"))  # a failed job gets nothing more
    ahead.then(second, lambda made: done.append(f"after {made}"))
    gate.set()
    assert ahead.result("b", second) == "b"
    with pytest.raises(ZeroDivisionError):
        ahead.result("c", bad)
    ahead.result("d", ahead.start("d", lambda: "d"))  # the jobs run in order: the last then is done by now
    assert done == ["after a", "b", "after b"]


def test_the_plan_made_ahead_is_the_plan_of_the_decoded_image(drape_pipe, tee):
    """The plan reads the TSDF and the chart map alone, so made before the decode it is the same plan."""
    r = drape_pipe(tee, seed=1)
    meta = r.gi.meta
    ahead = prepare(tee, r.layout, meta, r.gi.tsdf, r.gi.chart, True, 1e-4, 4, starts=True)
    inline = mesh_plan(tee, r.layout, r.gi, True)
    assert abs(ahead.plan.blend - inline.blend).max() == 0
    assert np.array_equal(ahead.plan.mesh.faces_f3, inline.mesh.faces_f3)
    assert ahead.finish._smoother is not None and ahead.starts_v3.shape == (len(inline.mesh.verts_v3), 3)
    assert ahead.resolution == meta.resolution
    assert ahead.finish._relaxer is None  # built on first use, unless asked for ahead
    relaxing = prepare(tee, r.layout, meta, r.gi.tsdf, r.gi.chart, True, 1e-4, 4, starts=False, relax=True)
    assert relaxing.finish._relaxer is not None and relaxing.finish._relaxer.inner == 4


def test_a_coarse_first_drape_plans_its_coarse_mesh_first(drape_pipe, tee):
    """The coarse finish runs first, so its plan is started first and the full-resolution one after it, each
    with its relax built (on the background thread after the plan, unless the finish needs it sooner)."""
    from diffgi.pipeline import _with

    pipe = _with(drape_pipe, finish_coarsen=2, fine_relax=2)
    pipe.__dict__.pop("_plan_ahead", None)
    pipe(tee, seed=3, relax=2, collide=False)
    keys = list(pipe._plans._jobs)
    r = drape_pipe.config.resolution
    assert [k[3] for k in keys] == [r // 2, r]
    assert all(pipe._plans._jobs[k].result().finish._relaxer is not None for k in keys)


def test_downsample_averages_the_pixels_each_coarse_pixel_covers():
    p = np.arange(3 * 8 * 8, dtype=np.float32).reshape(3, 8, 8)
    d = downsample(p, 4)
    assert d.shape == (3, 4, 4) and d[1, 2, 3] == p[1, 4:6, 6:8].mean()
    assert downsample(p, 8) is p
    with pytest.raises(ValueError, match="does not divide"):
        downsample(p, 3)


def test_a_coarse_mesh_is_the_plan_of_the_averaged_positions(drape_pipe, tee):
    """``mesh_resolution``: the mesh extracted at half the resolution from the decoded positions averaged 2 x 2 and
    the pattern's exact TSDF there; about a quarter of the vertices, still welded into one piece, its edges the
    drawn edges; the geometry image it returns is the full one."""
    full = drape_pipe(tee, seed=2, smooth=0, relax=0, collide=False)
    r = drape_pipe.config.resolution
    coarse = drape_pipe(tee, seed=2, smooth=0, relax=0, collide=False, mesh_resolution=r // 2)
    assert np.array_equal(coarse.gi.position, full.gi.position) and coarse.gi.resolution == r
    layout = pattern_layout(tee, drape_pipe.config.base_resolution)
    tsdf = pattern_tsdf(tee, layout, r // 2, drape_pipe.config.truncation)
    chart = np.where(tsdf > 0, chart_map(tee, layout, r // 2), -1).astype(np.int32)
    meta = dataclasses.replace(drape_pipe._meta(layout, seams_meta(tee), tee.name), resolution=r // 2)
    gi = GeometryImage(downsample(full.gi.position, r // 2), tsdf, chart, meta)
    plan = mesh_plan(tee, layout, gi, True)
    want = plan.blend @ gi.position.reshape(3, -1).T.astype(np.float64)
    np.testing.assert_allclose(coarse.mesh.verts_v3, want, atol=1e-9)
    assert 0.15 < len(coarse.mesh.verts_v3) / len(full.mesh.verts_v3) < 0.4
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = coarse.mesh.faces_f3
    n = len(coarse.mesh.verts_v3)
    adj = coo_matrix((np.ones(2 * len(f)), (f[:, [0, 1]].ravel(), f[:, [1, 2]].ravel())), shape=(n, n))
    assert connected_components(adj, directed=False)[0] == 1
    loose = drape_pipe(tee, seed=2, weld=False, mesh_resolution=r // 2)  # one UV per vertex before the weld
    edges = boundary_edges(loose.mesh.faces_f3)
    for k, panel in enumerate(tee.panels):
        on = np.isin(edges, loose.mesh.faces_f3[loose.mesh.face_groups_f == k]).all(axis=1)
        uv = loose.mesh.uvs_t2[np.unique(edges[on])]
        a = panel.outline(0.05)
        ab = np.roll(a, -1, axis=0) - a
        t = np.clip(((uv[:, None] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
        near = np.linalg.norm(uv[:, None] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
        assert np.percentile(near, 99) < 0.1, (panel.name, near.max())  # cm from the drawn outline


def test_bad_mesh_resolutions_are_refused(drape_pipe, tee):
    r = drape_pipe.config.resolution
    for bad in (r // 3, 3 * r // 4, 16, 2 * r):
        with pytest.raises(ValueError, match="mesh_resolution"):
            drape_pipe(tee, seed=0, mesh_resolution=bad)
    with pytest.raises(ValueError, match="exact_boundary"):
        drape_pipe(tee, seed=0, mesh_resolution=r // 2, exact_boundary=False)


def test_planning_ahead_changes_no_drape(drape_pipe, tee):
    """The pattern's half made on the background thread or after the decode: the same garment, bit for bit."""
    from diffgi.pipeline import _with

    ahead = drape_pipe(tee, seed=4, relax=2)
    later = _with(drape_pipe)
    later.plan_ahead = False
    later.__dict__.pop("_plan_ahead", None)  # its own store: nothing made ahead
    after = later(tee, seed=4, relax=2)
    assert np.array_equal(ahead.mesh.verts_v3, after.mesh.verts_v3)
    assert np.array_equal(ahead.mesh.faces_f3, after.mesh.faces_f3)

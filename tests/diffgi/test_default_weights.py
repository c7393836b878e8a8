"""The shipped default weights (``resources/weights``): they load with no argument, drape a shipped
example pattern onto the mannequin with the drawn panel edges, generate every family the label model trained on, and
generate from the example front views."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import REPO

from diffgi.garment.io.native import load_pattern
from diffgi.pipeline import DrapePipeline, LabelPipeline, default_weights

WEIGHTS = default_weights()


def _uv_boundary(mesh, group: int) -> np.ndarray:
    """``(B, 2)`` UVs (pattern cm) of the boundary of one group's UV chart."""
    fu = mesh.face_uvs_f3[mesh.face_groups_f == group]
    e = np.sort(np.concatenate([fu[:, [0, 1]], fu[:, [1, 2]], fu[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return mesh.uvs_t2[np.unique(edges[counts == 1])]


def test_the_shipped_models_are_model_folders_within_60_mb():
    folders = [WEIGHTS / "vae", WEIGHTS / "drape" / "generator", WEIGHTS / "drape" / "preview",
               WEIGHTS / "drape" / "student", WEIGHTS / "label" / "generator", WEIGHTS / "image" / "generator"]
    for folder in folders:
        assert (folder / "config.json").is_file() and (folder / "model.safetensors").is_file(), folder
    total = sum(f.stat().st_size for f in WEIGHTS.rglob("*") if f.is_file())
    assert total <= 60e6, f"{total / 1e6:.1f} MB"
    assert (WEIGHTS / "MODEL_CARD.md").is_file()


@pytest.fixture(scope="module")
def drape() -> DrapePipeline:
    return DrapePipeline.from_pretrained()


@pytest.mark.parametrize("family", ["tee", "skirt"])
def test_a_shipped_drape_stays_outside_the_mannequin_and_keeps_the_drawn_panels(drape, family):
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from diffgi.garment.body import mannequin
    from diffgi.garment.collision import BodyCollider

    pattern = load_pattern(REPO / "resources" / "examples" / "patterns" / f"{family}.json")
    result = drape(pattern, seed=0)
    mesh = result.mesh
    assert mesh.group_names == pattern.panel_names and len(mesh.faces_f3) > 1000
    # outside the mannequin, judged by a sampling of the body other than the pipeline's own
    inside = BodyCollider(mannequin(), samples=200_000, seed=1).inside(mesh.verts_v3)
    assert inside.mean() < 0.01, f"{inside.mean():.2%} of the vertices are inside the mannequin"
    # on the mannequin: the garment's box lies within the body's, widened by 30 cm
    body = mannequin()
    lo, hi = body.verts_v3.min(axis=0) - 0.3, body.verts_v3.max(axis=0) + 0.3
    assert (mesh.verts_v3.min(axis=0) > lo).all() and (mesh.verts_v3.max(axis=0) < hi).all()
    # sewn into one piece
    f = mesh.faces_f3
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = len(mesh.verts_v3)
    pieces, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    assert pieces == 1
    # each panel's UV boundary is its drawn outline (pattern cm), both ways
    for k, panel in enumerate(pattern.panels):
        uv = _uv_boundary(mesh, k)
        ring = shapely.LinearRing(panel.outline())
        to_outline = shapely.distance(ring, shapely.points(uv))
        outline_pts = shapely.get_coordinates(shapely.segmentize(ring, 0.5))
        to_boundary = shapely.distance(shapely.MultiPoint(uv), shapely.points(outline_pts))
        assert to_outline.max() < 0.3 and to_boundary.max() < 0.6, (panel.name, to_outline.max(), to_boundary.max())


def test_the_shipped_preview_decoder_gives_the_decoders_positions_averaged(drape):
    """``drape/preview/`` against the VAE decoder's positions averaged 2 x 2, on the tee's one-sample latent: within
    3 cm on average over the garment's coarse pixels (1.6-1.7 cm on the held-out garments when trained), and its
    preview drape one welded piece at half the resolution."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from diffgi.plan_ahead import downsample

    assert drape.preview is not None and drape.config.preview == "preview"
    pattern = load_pattern(REPO / "resources" / "examples" / "patterns" / "tee.json")
    full = drape(pattern, seed=0, ensemble=1, relax=0, collide=False)
    want = downsample(full.gi.position, 128)
    got = drape._positions(drape._decode_preview(full.latent))
    inside = (full.gi.tsdf > 0).reshape(128, 2, 128, 2).any(axis=(1, 3))
    err = np.linalg.norm(got - want, axis=0)[inside]
    assert err.mean() < 0.03, f"{err.mean() * 100:.2f} cm"
    quick = drape(pattern, seed=0, ensemble=1, relax=0, collide=False, preview_decode=True, steps=2)
    f, n = quick.mesh.faces_f3, len(quick.mesh.verts_v3)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    pieces, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    assert pieces == 1 and n < 0.4 * len(full.mesh.verts_v3)


def test_the_shipped_drape_is_the_students_and_near_the_generators_ensemble(drape):
    """The shipped drape takes its latent from the student (one evaluation); on the example patterns it lands within
    2 cm of the generator's mean of 8 four-step samples on average (0.40 and 0.52 cm when shipped, one sample 0.50
    and 0.62 cm; on the test split the student's full drape lies 4.4 cm from the physics drapes on average, the mean
    of 8 samples' 4.7 cm)."""
    from scipy.spatial import cKDTree

    assert drape.config.use_student and drape.student is not None
    for family in ("tee", "skirt"):
        pattern = load_pattern(REPO / "resources" / "examples" / "patterns" / f"{family}.json")
        by_student = drape(pattern, relax=0, smooth=0, collide=False)
        assert torch.equal(by_student.latent, drape(pattern, student=True, relax=0, smooth=0, collide=False).latent)
        sampled = drape(pattern, seed=0, student=False, relax=0, smooth=0, collide=False)
        gap = cKDTree(sampled.mesh.verts_v3).query(by_student.mesh.verts_v3)[0]
        assert gap.mean() < 0.02, f"{family}: {gap.mean() * 100:.2f} cm"
        one = drape(pattern, seed=0, student=False, ensemble=1, relax=0, smooth=0, collide=False)
        alone = cKDTree(sampled.mesh.verts_v3).query(one.mesh.verts_v3)[0]
        assert gap.mean() < alone.mean(), (family, gap.mean(), alone.mean())  # nearer the mean than one sample is


def test_the_shipped_drape_relaxes_its_edges_to_the_pattern_lengths(drape):
    from diffgi.relax import rest_edges, stretch

    assert drape.config.relax > 0
    pattern = load_pattern(REPO / "resources" / "examples" / "patterns" / "tee.json")
    raw = drape(pattern, seed=0, relax=0, smooth=0, collide=False).mesh
    shipped = drape(pattern, seed=0, collide=False).mesh
    edges, rest = rest_edges(raw)
    off_raw, off = (np.median(np.abs(stretch(m.verts_v3, edges, rest) - 1)) for m in (raw, shipped))
    assert off_raw > 0.1 and off < 0.5 * off_raw, (off_raw, off)  # the decoded surface is rough; relaxed, less so


def test_the_shipped_label_generator_makes_every_family_it_trained_on_named_after_its_panels():
    pipe = LabelPipeline.from_pretrained()
    trained = [x for x in pipe.config.labels if x not in pipe.config.untrained]
    assert sorted(trained) == ["dress", "hoodie", "jumpsuit", "skirt", "top", "trousers"]
    assert pipe.config.untrained == ("outfit",) and pipe.atlas is not None
    assert sorted(pipe.regions.classes) == trained  # the shape test of its samples (diffgi.garment_regions)
    with pytest.raises(ValueError, match="not trained on 'outfit'"):
        pipe("outfit")
    for label in trained:
        result = pipe(label, seed=0, steps=8, tries=1)
        assert len(result.mesh.faces_f3) > 100 and np.isfinite(result.mesh.verts_v3).all(), label
        panels = {p.name for p in pipe.atlas.classes[label]}
        assert panels & set(result.mesh.group_names), (label, result.mesh.group_names)
        assert result.garment_class == label and pipe.fit_of(result).label == label


def test_the_shipped_image_pipeline_generates_from_the_example_views():
    import OpenImageIO as oiio

    from diffgi.pipeline import ImagePipeline

    pipe = ImagePipeline.from_pretrained()
    assert pipe.encoder is None and pipe.image_size == 128  # its own encoder: no DINOv2 needed
    for name in ("dress_normals", "trousers_normals", "top_photo"):
        image = oiio.ImageBuf(str(REPO / "resources" / "examples" / "images" / f"{name}.png")).get_pixels(oiio.UINT8)
        result = pipe(np.ascontiguousarray(image[:, :, :3]), seed=0, tries=1)
        assert len(result.mesh.faces_f3) > 100 and np.isfinite(result.mesh.verts_v3).all(), name
        family = name.split("_")[0]
        assert f"(panels of {family})" in result.gi.meta.source, (name, result.gi.meta.source)
        assert result.garment_class == family and pipe.fit_of(result) is not None

"""The dataset generator on a couple of coarse garments: files, manifest, resume, shards, user meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from diffgi.garment.io.native import load_pattern
from diffgi.geometry_image import GeometryImage
from diffgi.obj_io import read_obj, write_obj
from diffgi.shapes import skirt_mesh
from training import make_dataset

pytest.importorskip("newton")


def test_two_garments_then_resume_then_grow(tmp_path):
    """The generator's bookkeeping on the five templates (their coarse drapes pass the plausibility check)."""
    out = tmp_path / "ds"
    args = ["--out", str(out), "--coarse", "--resolution", "64", "--sampler", "templates"]
    assert make_dataset.main(["--n", "2", *args]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert [g["index"] for g in manifest["garments"]] == [0, 1]
    for g in manifest["garments"]:
        folder = out / "garments" / f"g{g['index']:06d}"
        assert g["status"] == "done" and g["split"] in ("train", "val", "test")
        pattern = load_pattern(folder / "pattern.json")
        drape = read_obj(folder / "drape.obj")
        gi = GeometryImage.load(folder / "gi.exr")
        assert drape.group_names == pattern.panel_names == gi.meta.chart_names
        assert gi.resolution == 64 and gi.meta.seams and (gi.tsdf > 0).any()
        assert g["seam_gap_mm"] < 5.0
        cloth = np.load(folder / "cloth.npz")
        assert cloth["verts"].shape == (g["particles"], 3) and cloth["verts"].dtype == np.float32
    stamp = (out / "garments" / "g000000" / "gi.exr").stat().st_mtime_ns
    assert make_dataset.main(["--n", "2", *args]) == 0
    assert (out / "garments" / "g000000" / "gi.exr").stat().st_mtime_ns == stamp  # resumed, not redone
    # a larger set begins with the smaller one: the same garments in the same splits, only the new one draped
    splits = {g["index"]: (g["seed"], g["split"]) for g in manifest["garments"]}
    assert make_dataset.main(["--n", "3", *args]) == 0
    grown = json.loads((out / "manifest.json").read_text())
    assert [g["index"] for g in grown["garments"]] == [0, 1, 2]
    assert all(g["status"] == "done" for g in grown["garments"])
    assert {g["index"]: (g["seed"], g["split"]) for g in grown["garments"][:2]} == splits
    assert [g["seconds"] for g in grown["garments"][:2]] == [g["seconds"] for g in manifest["garments"]]
    assert (out / "garments" / "g000000" / "gi.exr").stat().st_mtime_ns == stamp
    assert (out / "garments" / "g000002" / "gi.exr").is_file()


def test_a_design_dataset_records_families_parameters_and_tags(tmp_path, capsys):
    out = tmp_path / "ds"
    assert make_dataset.main(["--n", "2", "--out", str(out), "--coarse", "--resolution", "64",
                              "--families", "skirt,trousers"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["sampler"] == "designs"
    assert manifest["ranges"] == [{"start": 0, "stop": 2, "families": ["skirt", "trousers"]}]
    for g in manifest["garments"]:
        assert g["family"] in ("skirt", "trousers") and g["design"]["family"] == g["family"]
        assert g["tags"][0] == g["family"]
        if g["family"] == "skirt":
            assert g["design"]["parts"]["skirt"]["kind"] in g["tags"]
        assert g["status"] == "done" or g["error"].startswith(("implausible", "pattern"))
    # growing it with another sampler, or other families for the garments it has, is refused
    assert make_dataset.main(["--n", "3", "--out", str(out), "--coarse", "--sampler", "templates"]) == 2
    assert "grow it with the same" in capsys.readouterr().err
    assert make_dataset.main(["--n", "2", "--out", str(out), "--coarse", "--families", "dress"]) == 2
    assert "to add families, ask for more garments than 2" in capsys.readouterr().err
    # adding a family: the next garments are drawn from it alone, the first two stay what they were
    assert make_dataset.main(["--n", "3", "--out", str(out), "--coarse", "--resolution", "64",
                              "--families", "top"]) == 0
    grown = json.loads((out / "manifest.json").read_text())
    assert grown["ranges"] == [{"start": 0, "stop": 2, "families": ["skirt", "trousers"]},
                               {"start": 2, "stop": 3, "families": ["top"]}]
    assert [g["design"] for g in grown["garments"][:2]] == [g["design"] for g in manifest["garments"]]
    assert grown["garments"][2]["family"] == "top"
    assert make_dataset.main(["--n", "3", "--out", str(tmp_path / "x"), "--families", "cape"]) == 2
    assert "unknown design family cape" in capsys.readouterr().err


def test_design_tags():
    d = {"parts": {"skirt": {"kind": "godet"}, "hood": {}, "sleeves": {"kind": "none"}, "bodice": {"front": "opening"}}}
    assert make_dataset.design_tags("dress", d) == ["dress", "hood", "godet", "sleeveless", "open_front"]
    d = {"parts": {"sleeves": {"kind": "long", "cuff": 5.0}, "trousers": {"fit": "flared", "cuff": 0.0}}}
    assert make_dataset.design_tags("jumpsuit", d) == ["jumpsuit", "cuffs", "flared"]
    assert "cuffed" in make_dataset.design_tags("trousers", {"parts": {"trousers": {"fit": "slim", "cuff": 4.0}}})
    assert make_dataset.design_tags("tee", None) == ["tee"]


def test_seeds_and_splits_are_stable():
    assert make_dataset.garment_seed(0, 5) == make_dataset.garment_seed(0, 5) != make_dataset.garment_seed(1, 5)
    splits = [make_dataset.split_of(make_dataset.garment_seed(0, g)) for g in range(400)]
    assert 0.85 < splits.count("train") / 400 < 0.95 and splits.count("test") > 5


def test_shards_merge(tmp_path):
    # shard manifests written by two machines merge into one
    for i, idx in ((0, 0), (1, 1)):
        part = {"seed": 0, "n": 2, "shard": [i, 2], "coarse": True, "resolution": 64,
                "garments": [{"index": idx, "seed": 1, "split": "train", "family": "skirt", "status": "done"}]}
        (tmp_path / f"manifest-{i}-of-2.json").write_text(json.dumps(part))
    merged = make_dataset.merge_manifests(tmp_path)
    assert [g["index"] for g in merged["garments"]] == [0, 1] and merged["counts"]["train"] == 2


def test_user_meshes_with_stitch_lines(tmp_path):
    import trimesh

    src = tmp_path / "garmageset"
    src.mkdir()
    skirt = skirt_mesh(max_area=20.0)
    write_obj(src / "skirt.obj", skirt)
    # GarmageSet-style stitches: 'l i j' joining the two panels' side vertices
    front = np.flatnonzero(np.isin(np.arange(len(skirt.verts_v3)), skirt.faces_f3[skirt.face_groups_f == 0]))
    back = np.flatnonzero(np.isin(np.arange(len(skirt.verts_v3)), skirt.faces_f3[skirt.face_groups_f == 1]))
    with (src / "skirt.obj").open("a") as fh:
        for a, b in zip(front[:3], back[:3], strict=True):
            fh.write(f"l {a + 1} {b + 1}\n")
    trimesh.creation.box().export(src / "box.glb")
    out = tmp_path / "gis"
    assert make_dataset.main(["--from-meshes", str(src), "--out", str(out), "--resolution", "64"]) == 0
    gi = GeometryImage.load(out / "garments" / "skirt" / "gi.exr")
    assert gi.meta.seams == ({"a": ["front"], "b": ["back"], "stitches": 3},)
    assert GeometryImage.load(out / "garments" / "box" / "gi.exr").resolution == 64


def test_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit):
        make_dataset.main(["--n", "2", "--out", str(tmp_path), "--shard", "3/2"])
    assert make_dataset.main(["--from-meshes", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "none" in capsys.readouterr().err


def test_a_rejected_garment_is_not_draped_again_unless_asked(tmp_path):
    out = tmp_path / "ds"
    out.mkdir()
    gseed = make_dataset.garment_seed(0, 0)
    family, _, design, _ = make_dataset.sampled_garment(gseed, "designs", ("skirt",))
    rejected = {"index": 0, "seed": gseed, "split": make_dataset.split_of(gseed), "family": family,
                "design": json.loads(json.dumps(design)), "status": "failed", "error": "implausible drape: earlier"}
    (out / "manifest.json").write_text(json.dumps({
        "seed": 0, "n": 1, "sampler": "designs", "coarse": True, "resolution": 64,
        "ranges": [{"start": 0, "stop": 1, "families": ["skirt"]}], "garments": [rejected]}))
    args = ["--n", "1", "--out", str(out), "--coarse", "--resolution", "64"]
    assert make_dataset.main(args) == 0
    again = json.loads((out / "manifest.json").read_text())["garments"][0]
    assert again["error"] == "implausible drape: earlier" and not (out / "garments").exists()  # not draped again
    assert make_dataset.main([*args, "--retry-failed"]) == 0  # after a physics fix: draped again
    redone = json.loads((out / "manifest.json").read_text())["garments"][0]
    assert redone.get("error") != "implausible drape: earlier"
    assert (redone["status"] == "done") == (out / "garments" / "g000000" / "gi.exr").is_file()

"""The drape store: a dataset packed into shards, rebuilt from them on a fresh machine, checked against the code."""

from __future__ import annotations

import json

import numpy as np
import pytest

from diffgi.geometry_image import GeometryImage
from diffgi.obj_io import read_obj
from training import drape_store, family_ranges, make_dataset

pytest.importorskip("newton")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("store") / "ds"
    assert make_dataset.main(["--n", "2", "--out", str(out), "--coarse", "--resolution", "64",
                              "--sampler", "templates"]) == 0
    return out


def test_quantised_positions_are_within_a_tenth_of_a_millimetre():
    v = np.random.default_rng(0).uniform([-0.5, 0.0, -0.3], [0.5, 1.8, 0.3], (500, 3))
    q, lo, step = drape_store.quantise(v)
    assert q.dtype == np.uint16 and np.abs(drape_store.dequantise(q, lo, step) - v).max() < 2e-5


def test_pack_unpack_rebuilds_the_dataset(dataset, tmp_path):
    store = tmp_path / "store"
    assert drape_store.main(["pack", str(dataset), str(store)]) == 0
    assert sorted(p.name for p in store.iterdir()) == ["manifest.json", "shard-0000.npz"]
    assert drape_store.pack(dataset, store)["added"] == 0  # packing again adds nothing
    size = drape_store.store_bytes(store)
    raw = sum(p.stat().st_size for p in (dataset / "garments").rglob("*") if p.is_file())
    assert size < 0.2 * raw
    rebuilt = tmp_path / "rebuilt"
    assert drape_store.main(["unpack", str(store), str(rebuilt), "--resolution", "64"]) == 0
    for g in json.loads((dataset / "manifest.json").read_text())["garments"]:
        a, b = (d / "garments" / f"g{g['index']:06d}" for d in (dataset, rebuilt))
        ma, mb = read_obj(a / "drape.obj"), read_obj(b / "drape.obj")
        assert ma.group_names == mb.group_names and np.array_equal(ma.faces_f3, mb.faces_f3)
        assert np.abs(ma.verts_v3 - mb.verts_v3).max() < 1e-4  # OBJ digits and the 16-bit steps
        ga, gb = GeometryImage.load(a / "gi.exr"), GeometryImage.load(b / "gi.exr")
        assert np.array_equal(ga.tsdf, gb.tsdf) and np.abs(ga.position - gb.position).max() < 1e-3
        assert (a / "pattern.json").read_text() == (b / "pattern.json").read_text()
    manifest = json.loads((rebuilt / "manifest.json").read_text())
    assert [g["index"] for g in manifest["garments"]] == [0, 1]
    # the rebuilt folder is a dataset make_dataset resumes: nothing is draped again
    assert drape_store.unpack(store, rebuilt, 64)["made"] == 0
    two = tmp_path / "two"  # a shard per process: the same files
    assert drape_store.unpack(store, two, 64, workers=2)["made"] == 2
    assert (two / "garments" / "g000001" / "pattern.json").read_text() == \
        (rebuilt / "garments" / "g000001" / "pattern.json").read_text()


def test_a_garment_whose_mesh_changed_is_refused_by_name(dataset, tmp_path):
    store = tmp_path / "store"
    drape_store.pack(dataset, store)
    shard = store / "shard-0000.npz"
    with np.load(shard) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["digest"] = np.array(["0" * 16] * len(arrays["digest"]))
    np.savez_compressed(shard, **arrays)
    with pytest.raises(drape_store.StoreError, match="garment 0 .*triangulation changed"):
        drape_store.unpack(store, tmp_path / "x", 64)


def test_the_family_table_counts_made_and_kept(dataset, tmp_path, capsys):
    store = tmp_path / "store"
    drape_store.pack(dataset, store)
    rows = drape_store.family_table(store)
    assert sum(r["made"] for r in rows) == 2 and all(r["kept"] <= r["made"] for r in rows)
    assert drape_store.main(["table", str(store)]) == 0
    assert "| family | made | kept |" in capsys.readouterr().out
    assert drape_store.main(["unpack", str(tmp_path / "nowhere"), str(tmp_path / "y")]) == 2
    assert "not a drape store" in capsys.readouterr().err


def test_the_repositorys_store_matches_the_code_that_rebuilds_it():
    """The kept set (``data/drapes``) was draped on cloth meshes this code must make again, triangle for triangle;
    a drifted triangulation library or mesher shows here, not on a fresh clone's unpack."""
    import json as _json
    from pathlib import Path

    from diffgi.garment.drape import cloth_mesh
    from diffgi.garment.io.native import pattern_from_dict

    store = Path(__file__).resolve().parents[2] / "data" / "drapes"
    shards = sorted(store.glob("shard-*.npz"))
    if not shards:
        pytest.skip("no drape store in this checkout")
    manifest = _json.loads((store / "manifest.json").read_text())
    settings = make_dataset.drape_settings(bool(manifest.get("coarse", False)))
    garments = drape_store._read_shard(shards[0])
    kept = {g["index"] for g in manifest["garments"] if g["status"] == "done"}
    assert set(garments) <= kept
    for index in sorted(garments)[:3]:
        g = garments[index]
        cm = cloth_mesh(pattern_from_dict(_json.loads(g["pattern"]), validate=False), settings)
        assert make_dataset.faces_digest(cm.faces_f3) == g["digest"] and len(cm.xyz_v3) == len(g["q"]), index


def test_a_store_grows_by_family_ranges_and_refuses_others(tmp_path):
    """Adding families to a kept set: the dataset's ranges must begin with the store's (same starts, same
    families), or its garments' indices would mean other garments."""
    six = list(family_ranges.FIRST_FAMILIES)
    store = tmp_path / "store"
    store.mkdir()
    old = {"sampler": "designs", "n": 4, "families": [], "seed": 0, "coarse": False,
           "garments": [{"index": 0, "family": "top", "status": "done"}]}
    (store / "manifest.json").write_text(json.dumps(old))
    grown = {"sampler": "designs", "n": 6, "seed": 0, "coarse": False,
             "ranges": [{"start": 0, "stop": 4, "families": six}, {"start": 4, "stop": 6, "families": ["top"]}],
             "garments": [{"index": 5, "family": "top", "status": "done"}]}
    merged = drape_store._merged_manifest(store, grown)
    assert [g["index"] for g in merged["garments"]] == [0, 5] and merged["ranges"] == grown["ranges"]
    other = {**grown, "ranges": [{"start": 0, "stop": 6, "families": ["top"]}]}
    with pytest.raises(drape_store.StoreError, match="drawn from the families"):
        drape_store._merged_manifest(store, other)

"""A small run of the resolution study writes its table and plot."""

from __future__ import annotations

import csv

from diffgi.obj_io import write_obj
from diffgi.shapes import skirt_mesh
from training import resolution_study


def test_small_study_writes_csv_and_png(tmp_path, capsys):
    src = tmp_path / "meshes"
    src.mkdir()
    write_obj(src / "a.obj", skirt_mesh(max_area=10.0))
    write_obj(src / "b.obj", skirt_mesh(max_area=10.0, cutout=False, hem=150.0))
    out = tmp_path / "rs"
    code = resolution_study.main(["--meshes", str(src), "--resolutions", "64", "128", "--samples", "2000",
                                  "--out", str(out)])
    assert code == 0
    rows = list(csv.DictReader((out / "resolution_study.csv").open()))
    assert len(rows) == 4 and {r["mesh"] for r in rows} == {"a", "b"}
    summary = list(csv.DictReader((out / "summary.csv").open()))
    assert [int(s["resolution"]) for s in summary] == [64, 128]
    # at 64 the TSDF reconstruction is closer to the mesh than the occupancy one
    assert float(summary[0]["hd_tsdf_mean"]) < float(summary[0]["hd_occupancy_mean"])
    assert (out / "resolution_study.png").stat().st_size > 10_000
    assert "TSDF better" in capsys.readouterr().out


def test_missing_mesh_is_an_error(tmp_path, capsys):
    assert resolution_study.main(["--meshes", str(tmp_path / "none.obj"), "--out", str(tmp_path)]) == 2
    assert "none.obj" in capsys.readouterr().err

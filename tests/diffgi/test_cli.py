"""The ``diffgi convert`` command: outputs, previews, folder mode, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from diffgi.cli import main
from diffgi.geometry_image import GeometryImage
from diffgi.obj_io import write_obj
from diffgi.shapes import skirt_mesh


def test_convert_one_mesh_with_preview(tmp_path, skirt, capsys):
    src = tmp_path / "skirt.obj"
    write_obj(src, skirt)
    out, png = tmp_path / "skirt.exr", tmp_path / "skirt.png"
    assert main(["convert", str(src), str(out), "--resolution", "128", "--preview", str(png)]) == 0
    gi = GeometryImage.load(out)
    assert gi.resolution == 128 and gi.meta.chart_names == ["front", "back"]
    img = oiio.ImageBuf(str(png))
    pixels = img.get_pixels(oiio.UINT8)
    assert pixels.shape[2] == 3 and pixels.std() > 20  # a real picture, not a flat fill
    assert "2 charts" in capsys.readouterr().out


def test_folder_mode_converts_everything_and_resumes(tmp_path, capsys):
    src = tmp_path / "meshes"
    (src / "sub").mkdir(parents=True)
    write_obj(src / "a.obj", skirt_mesh(max_area=20.0))
    write_obj(src / "sub" / "b.obj", skirt_mesh(max_area=20.0, cutout=False))
    (src / "notes.txt").write_text("not a mesh")
    out = tmp_path / "gis"
    assert main(["convert", str(src), str(out), "--resolution", "64", "--preview", str(tmp_path / "png")]) == 0
    assert (out / "a.exr").is_file() and (out / "sub" / "b.exr").is_file()
    assert (tmp_path / "png" / "sub" / "b.png").is_file()
    stamp = (out / "a.exr").stat().st_mtime_ns
    assert main(["convert", str(src), str(out), "--resolution", "64"]) == 0
    assert (out / "a.exr").stat().st_mtime_ns == stamp  # existing outputs are kept


def test_folder_mode_reports_bad_meshes(tmp_path, capsys):
    src = tmp_path / "meshes"
    src.mkdir()
    write_obj(src / "good.obj", skirt_mesh(max_area=20.0))
    (src / "bad.obj").write_text("v 0 0 0\n")
    out = tmp_path / "gis"
    assert main(["convert", str(src), str(out), "--resolution", "64"]) == 2
    err = capsys.readouterr().err
    assert "bad.obj" in err and "1 of 2 meshes failed" in err
    assert (out / "good.exr").is_file() and not (out / "bad.exr").exists()


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["convert", "{tmp}/missing.obj", "{tmp}/o.exr"], "no such mesh"),
        (["convert", "{tmp}/empty.obj", "{tmp}/o.exr"], "empty"),
        (["convert", "{tmp}/nan.obj", "{tmp}/o.exr"], "NaN"),
        (["convert", "{tmp}/flat.obj", "{tmp}/o.exr"], "zero UV area"),
        (["convert", "{tmp}/good.obj", "{tmp}/o.exr", "--resolution", "100"], "power of two"),
        (["convert", "{tmp}/good.obj", "{tmp}/o.exr", "--preview", "{tmp}/p.jpg"], ".png"),
    ],
)
def test_errors_are_one_line_and_exit_2(tmp_path, args, msg):
    (tmp_path / "empty.obj").write_text("# no faces\n")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 2 0\nf 1/1 2/2 3/3\n")
    write_obj(tmp_path / "good.obj", skirt_mesh(max_area=20.0))
    argv = [a.format(tmp=tmp_path) for a in args]
    proc = subprocess.run([sys.executable, "-m", "diffgi.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "o.exr").exists()
    assert not list(tmp_path.glob(".o.*"))  # no temporary leftovers


def test_output_folders_are_created(tmp_path, skirt):
    src = tmp_path / "skirt.obj"
    write_obj(src, skirt)
    out = tmp_path / "new" / "deeper" / "skirt.exr"
    assert main(["convert", str(src), str(out), "--resolution", "64", "--preview", str(tmp_path / "p" / "a.png")]) == 0
    assert out.is_file() and (tmp_path / "p" / "a.png").is_file()


def test_usage_error_exits_2():
    proc = subprocess.run([sys.executable, "-m", "diffgi.cli", "convert"], capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_preview_image_layout(skirt):
    from diffgi.convert import mesh_to_gi
    from diffgi.preview import preview_image

    gi = mesh_to_gi(skirt, resolution=64)
    img = preview_image(gi, tile=128)
    assert img.shape == (128, 3 * 128 + 16, 3) and img.dtype == np.uint8
    tsdf_tile = img[:, 128 + 8 : 2 * 128 + 8]
    assert (tsdf_tile == 0).all(axis=2).any()  # the zero level is drawn


def test_extract_writes_an_obj_that_others_read(tmp_path, skirt):
    import trimesh

    from diffgi.convert import mesh_to_gi
    from diffgi.obj_io import read_obj

    gi_path = tmp_path / "skirt.exr"
    mesh_to_gi(skirt, resolution=64).save(gi_path)
    out = tmp_path / "skirt.obj"
    assert main(["extract", str(gi_path), str(out)]) == 0
    ours = read_obj(out)
    assert ours.group_names == ["front", "back"] and ours.has_uvs
    tm = trimesh.load(out, force="mesh", process=False)
    assert len(tm.faces) == len(ours.faces_f3) and tm.visual.uv is not None
    pv = pytest.importorskip("pyvista")
    poly = pv.read(out)
    assert poly.n_cells == len(ours.faces_f3) and poly.active_texture_coordinates is not None


def test_extract_errors(tmp_path):
    argv = ["extract", str(tmp_path / "no.exr"), str(tmp_path / "o.obj")]
    proc = subprocess.run([sys.executable, "-m", "diffgi.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2 and "no such geometry image" in proc.stderr

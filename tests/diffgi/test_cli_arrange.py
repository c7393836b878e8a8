"""``diffgi arrange`` and ``diffgi drape --physics``: a place on the body for every panel, a Newton drape from it."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from diffgi import cli
from diffgi.garment import templates
from diffgi.garment.io.native import load_pattern, save_pattern
from diffgi.obj_io import read_obj


def test_arrange_writes_a_placement_for_every_panel(tmp_path, capsys):
    tee = templates.make("tee")
    save_pattern(tmp_path / "tee.json", tee)
    assert cli.main(["arrange", str(tmp_path / "tee.json"), str(tmp_path / "out" / "reset.json"), "--reset"]) == 0
    out = capsys.readouterr().out
    assert "left_sleeve_f: left front sleeve -> left_upper_arm_front" in out and "6 panels arranged" in out
    arranged = load_pattern(tmp_path / "out" / "reset.json")
    assert arranged.panel_names == tee.panel_names and arranged.seams == tee.seams
    assert all(p.wrap is not None for p in arranged.panels)
    assert cli.main(["arrange", str(tmp_path / "tee.json"), str(tmp_path / "kept.json")]) == 0
    assert load_pattern(tmp_path / "kept.json") == tee  # placed panels keep their placement
    assert "front: front bodice -> kept" in capsys.readouterr().out


def test_arrange_errors(tmp_path, capsys):
    save_pattern(tmp_path / "p.json", templates.make("skirt"))
    assert cli.main(["arrange", str(tmp_path / "p.json"), str(tmp_path / "p.obj")]) == 2
    assert "give a .json output" in capsys.readouterr().err
    assert cli.main(["arrange", str(tmp_path / "nope.json"), str(tmp_path / "o.json")]) == 2
    assert "no such pattern file" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


def test_drape_physics_from_the_arrangement(tmp_path, capsys):
    pytest.importorskip("newton")
    os.environ.setdefault("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
    save_pattern(tmp_path / "skirt.json", templates.make("skirt"))
    out = tmp_path / "skirt.obj"
    assert cli.main(["drape", str(tmp_path / "skirt.json"), str(out), "--physics", "--reset"]) == 0
    text = capsys.readouterr().out
    assert "particles" in text and "plausible drape" in text and "edge stretch" in text
    mesh = read_obj(out)
    assert mesh.group_names == ["front", "back"] and mesh.uvs_t2 is not None
    y = mesh.verts_v3[:, 1]
    waist = templates.Body().waist_height / 100
    assert waist - 0.25 < y.max() < waist + 0.03  # hangs from the waist, slid at most to the hips
    assert np.ptp(mesh.verts_v3[:, 2]) < 0.45  # round the body, not spread out

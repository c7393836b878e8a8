"""Project files, exports, autosave and recovery (no Qt)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from helpers import REPO

from app.model import edits
from app.model.files import (
    autosave_path,
    export_obj,
    export_pattern,
    recover,
    recoverable,
    remove_autosave,
    write_autosave,
)
from app.model.project import from_template, load_project, open_any, project_to_dict, save_project
from diffgi.garment.io.native import save_pattern


@pytest.fixture
def home(tmp_path, monkeypatch):
    monkeypatch.setenv("DIFFGI_STUDIO_HOME", str(tmp_path / "home"))
    return tmp_path / "home"


def test_project_round_trip_and_open_any(tmp_path):
    p = edits.set_panel_properties(from_template("tee", seed=7), "front", symmetric=True)
    p = edits.move_panel(p, "back", 3.0, -2.0)
    save_project(tmp_path / "t.dgs", p)
    q = load_project(tmp_path / "t.dgs")
    assert q == p and project_to_dict(q) == project_to_dict(p)
    assert open_any(tmp_path / "t.dgs") == (p, "project")
    save_pattern(tmp_path / "skirt.json", from_template("skirt").pattern)
    opened, kind = open_any(tmp_path / "skirt.json")
    assert kind == "native" and opened.template is None and opened.pattern == from_template("skirt").pattern
    # a pattern being edited may hold a self-intersecting panel: it saves and opens (it is flagged, not refused)
    front = p.pattern.panel("front")
    i = front.vertices.index((20.0, 62.0))
    broken = edits.move_vertex(p, "front", i, (-30.0, 10.0))
    assert broken.pattern.panel("front").problem() is not None
    save_project(tmp_path / "b.dgs", broken)
    assert load_project(tmp_path / "b.dgs") == broken


@pytest.mark.parametrize("content", [b"", b"{not json", b'{"format": "something-else"}', b"\x00\x01binary"])
def test_corrupt_or_foreign_files_are_refused_with_a_message(tmp_path, content):
    path = tmp_path / "x.dgs"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=str(path.name)):
        open_any(path)
    with pytest.raises(FileNotFoundError):
        open_any(tmp_path / "missing.dgs")


def test_export_obj_has_groups_and_uvs_and_optionally_the_mannequin(tmp_path):
    from diffgi.garment.body import mannequin
    from diffgi.obj_io import read_obj
    from diffgi.shapes import skirt_mesh

    mesh = skirt_mesh()
    export_obj(tmp_path / "g.obj", mesh)
    back = read_obj(tmp_path / "g.obj")
    assert back.group_names == mesh.group_names and np.allclose(back.uvs_t2, mesh.uvs_t2, atol=1e-6)
    scene = trimesh.load(tmp_path / "g.obj", force="scene", split_groups=True, process=False)
    assert len(scene.geometry) == len(mesh.group_names)
    assert all(g.visual.uv is not None and len(g.visual.uv) == len(g.vertices) for g in scene.geometry.values())
    body = mannequin()
    export_obj(tmp_path / "gb.obj", mesh, body=body)
    both = read_obj(tmp_path / "gb.obj")
    assert both.group_names == [*mesh.group_names, "mannequin"]
    assert len(both.verts_v3) == len(mesh.verts_v3) + len(body.verts_v3)


def test_export_pattern_svg_and_dxf(tmp_path):
    from diffgi.garment.io import load_any

    p = from_template("skirt")
    assert export_pattern(tmp_path / "s.svg", p) == "svg" and (tmp_path / "s.svg").read_text().startswith("<")
    assert export_pattern(tmp_path / "s.dxf", p) == "dxf"
    assert load_any(tmp_path / "s.dxf").panel_names == p.pattern.panel_names
    with pytest.raises(ValueError, match=".svg or .dxf"):
        export_pattern(tmp_path / "s.png", p)


def test_autosave_of_a_live_session_is_not_offered_a_dead_one_is(home):
    p = from_template("tee")
    path = write_autosave(p, source="/somewhere/tee.dgs")
    assert path == autosave_path() and recoverable() == []  # this process is alive
    # a session that crashed: a process that wrote its autosave and was killed
    code = ("import os, signal; from app.model.files import write_autosave; from app.model.project import "
            "from_template; write_autosave(from_template('skirt')); os.kill(os.getpid(), signal.SIGKILL)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env={**os.environ}, timeout=60)
    assert r.returncode == -9
    found = recoverable()
    assert len(found) == 1
    project, source, when = recover(found[0])
    assert project.pattern.name == "skirt" and source is None and when > 0
    remove_autosave()
    assert not path.exists()
    found[0].write_text("{damaged")
    with pytest.raises(ValueError, match="not valid JSON"):
        recover(found[0])
    json.loads(json.dumps(project_to_dict(project)))


def test_exported_patterns_carry_labels_and_the_fabric_side(tmp_path):
    from diffgi.garment.io import load_any

    p = edits.set_panel_properties(from_template("skirt"), "front", label="cut 1 on fold")
    p = edits.set_panel_properties(p, "back", wrong_side=True)
    export_pattern(tmp_path / "s.dxf", p)
    back = load_any(tmp_path / "s.dxf")
    assert back.panel("front").label == "cut 1 on fold" and back.panel("back").label == "(cut wrong side out)"
    export_pattern(tmp_path / "s.svg", p)
    svg = (tmp_path / "s.svg").read_text()
    assert "cut 1 on fold" in svg and "(cut wrong side out)" in svg

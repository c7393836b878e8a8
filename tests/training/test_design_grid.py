"""The grid of kept drapes across the design families (the arranged start stands in for a drape: no physics)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from diffgi.garment.arrange.auto import auto_arrange
from diffgi.garment.designs import FAMILIES, sample
from diffgi.garment.drape import DrapeResult, DrapeSettings, cloth_mesh
from diffgi.obj_io import write_obj
from training import design_grid

pytest.importorskip("pyvista")


def test_one_row_per_family_with_its_kept_garments(tmp_path, capsys):
    from PIL import Image

    garments = []
    for index, family in enumerate(["skirt", "top", "skirt"]):
        s = sample(family, index)
        pattern = auto_arrange(s.pattern, s.body).pattern
        cm = cloth_mesh(pattern, DrapeSettings(max_area_cm2=30.0, spacing_cm=5.0))
        mesh = DrapeResult(cm.xyz_v3, cm.faces_f3, cm.uv_v2, cm.panel_v, pattern.panel_names, cm.seam_pairs)
        folder = tmp_path / "garments" / f"g{index:06d}"
        folder.mkdir(parents=True)
        write_obj(folder / "drape.obj", mesh.to_uvmesh())
        garments.append({"index": index, "family": family, "status": "done", "design": s.params(),
                         "tags": [family]})
    garments.append({"index": 3, "family": "dress", "status": "failed", "error": "implausible drape: x"})
    (tmp_path / "manifest.json").write_text(json.dumps({"sampler": "designs", "garments": garments}))
    out = tmp_path / "grid.png"
    assert design_grid.main(["--data", str(tmp_path), "--out", str(out), "--per-family", "2"]) == 0
    img = np.asarray(Image.open(out).convert("RGB")).astype(float)
    w, h = design_grid.CELL
    assert img.shape == (len(FAMILIES) * h, 4 * w, 3)  # a row per family, two garments of two views each

    def cell(row: int, col: int) -> np.ndarray:
        return img[row * h + 20:(row + 1) * h, col * w:(col + 1) * w]

    skirt, top = FAMILIES.index("skirt"), FAMILIES.index("top")
    assert all(cell(skirt, c).std() > 10 for c in range(4))  # two skirts, front and side
    assert cell(top, 0).std() > 10 and cell(top, 2).std() < 1  # one top; the rest of its row is blank
    assert cell(FAMILIES.index("dress"), 0).std() < 1  # the failed dress is not shown
    later, _ = design_grid.grid(tmp_path, per_family=2, start=1)  # garments 1 on: one top, one skirt
    later = later.astype(float)
    assert later[skirt * h + 20:(skirt + 1) * h, 2 * w:3 * w].std() < 1  # the first skirt (g0) is left out
    assert later[skirt * h + 20:(skirt + 1) * h, 0:w].std() > 10
    assert design_grid.main(["--data", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert "no manifest" in capsys.readouterr().err

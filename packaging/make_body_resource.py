"""Write ``resources/body/mean_all.npz`` (the realistic default body) from GarmentCode's average body.

    python packaging/make_body_resource.py [../shared/fixtures/bodies/garmentcode]

The archive holds ``verts`` (V, 3) float32 metres, ``faces`` (F, 3) uint16 and ``part`` (V,) uint8 (0 torso and
head, 1 left arm, 2 right arm, 3 left leg, 4 right leg; see :mod:`diffgi.garment.body.scan`). Vertices the
segmentation leaves out take the part of their nearest labelled neighbour. The body's licence and attribution
are copied beside it.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PARTS = {"body": 0, "face_internal": 0, "left_arm": 1, "right_arm": 2, "left_leg": 3, "right_leg": 4}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    src = Path(argv[0]) if argv else REPO.parent / "shared" / "fixtures" / "bodies" / "garmentcode"
    sys.path.insert(0, str(REPO))
    from scipy.spatial import cKDTree

    from diffgi.atomic import atomic_path
    from diffgi.obj_io import read_obj

    mesh = read_obj(src / "mean_all.obj")
    seg = json.loads((src / "ggg_body_segmentation.json").read_text())
    part = np.full(len(mesh.verts_v3), 255, dtype=np.uint8)
    for name, k in PARTS.items():
        part[np.asarray(seg[name], dtype=np.int64)] = k
    missing = part == 255
    if missing.any():
        tree = cKDTree(mesh.verts_v3[~missing])
        part[missing] = part[~missing][tree.query(mesh.verts_v3[missing])[1]]
    out = REPO / "resources" / "body"
    with atomic_path(out / "mean_all.npz") as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, verts=mesh.verts_v3.astype(np.float32), faces=mesh.faces_f3.astype(np.uint16),
                            part=part)
    shutil.copy(src / "LICENSE", out / "mean_all.LICENSE")
    shutil.copy(src / "ATTRIBUTION.md", out / "mean_all.ATTRIBUTION.md")
    print(f"{out / 'mean_all.npz'}: {len(mesh.verts_v3)} vertices, {len(mesh.faces_f3)} faces, "
          f"{missing.sum()} unlabelled vertices given their neighbour's part")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Fingerprints of what the pinned geometry libraries make on fixed inputs, through the project's own code.

Each library that shapes the mannequin, the cloth meshes, the physics drapes and so the training data and the
weights (manifold3d, triangle, shapely, trimesh, xatlas, scipy, newton/warp) is run on a fixed input; its output is
summarised (array shapes, a hash of integer arrays, statistics of float arrays) and compared with the summary
recorded under the versions ``constraints.txt`` pins (``tests/fingerprints.json``). A library whose output changes
fails ``tests/test_fingerprints.py``, naming itself and its installed and pinned versions: drift is seen, not
absorbed.

After a deliberate re-pin, record the new summaries (and remake what depends on them, e.g. the shipped mannequin)::

    python tests/fingerprints.py --write
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RECORD = HERE / "fingerprints.json"
CONSTRAINTS = HERE.parent / "constraints.txt"


def summary(**arrays: np.ndarray | float | int) -> dict:
    """A JSON-able summary: shape and sha256 of integer arrays, shape and moments of float arrays, floats as is."""
    out: dict = {}
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.dtype.kind in "iub":
            digest = hashlib.sha256(np.ascontiguousarray(a, np.int64)).hexdigest()
            out[name] = {"shape": list(a.shape), "sha256": digest}
        elif a.ndim == 0:
            out[name] = float(a)
        else:
            flat = a.reshape(len(a), -1) if a.ndim > 1 else a[:, None]
            out[name] = {"shape": list(a.shape), "mean": flat.mean(axis=0).tolist(), "std": flat.std(axis=0).tolist(),
                         "min": flat.min(axis=0).tolist(), "max": flat.max(axis=0).tolist(),
                         "head": flat[:2].tolist()}
    return out


def _manifold3d() -> dict:
    from diffgi.garment.body import dress_form

    body = dress_form()
    return summary(faces=body.faces_f3, verts=body.verts_v3)


def _triangle() -> dict:
    from diffgi.garment import templates
    from diffgi.garment.drape import DrapeSettings, cloth_mesh

    cloth = cloth_mesh(templates.make("tee"), DrapeSettings())
    return summary(faces=cloth.faces_f3, uvs=cloth.uv_v2, seam_pairs=cloth.seam_pairs)


def _trimesh_shapely() -> dict:
    from diffgi.garment.body import torso_circumference
    from diffgi.garment.collision import BodyCollider
    from diffgi.obj_io import read_obj
    from diffgi.paths import resources_dir

    body = read_obj(resources_dir() / "body" / "default_body.obj")
    collider = BodyCollider(body, samples=5000, seed=3)
    return summary(waist=torso_circumference(body, 1.0), points=collider.points_s3, normals=collider.normals_s3)


def _xatlas() -> dict:
    from diffgi.charts import mesh_charts
    from diffgi.mesh import UVMesh
    from diffgi.shapes import skirt_mesh

    skirt = skirt_mesh()
    bare = UVMesh(verts_v3=skirt.verts_v3, faces_f3=skirt.faces_f3)
    charted, face_chart, _ = mesh_charts(bare, mode="xatlas")
    return summary(face_uvs=charted.face_uvs_f3, uvs=charted.uvs_t2, face_chart=face_chart)


def _scipy() -> dict:
    from diffgi.tsdf import edt_tsdf

    yy, xx = np.mgrid[0:256, 0:256]
    mask = ((xx - 120.3) ** 2 / 90.0**2 + (yy - 131.7) ** 2 / 60.0**2 < 1.0) & ~((xx > 100) & (xx < 130) & (yy < 150))
    return summary(tsdf=edt_tsdf(mask, 15.0))


def _newton() -> dict:
    from diffgi.garment import templates
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import DrapeSettings, drape

    short = DrapeSettings(max_area_cm2=30.0, spacing_cm=5.0, sew_frames=10, ramp_frames=5, settle_frames=5)
    result = drape(templates.make("skirt"), mannequin(), short)
    return summary(positions=result.verts_v3)


# library -> (the distributions whose versions it depends on, the fingerprint)
FINGERPRINTS: dict[str, tuple[tuple[str, ...], Callable[[], dict]]] = {
    "manifold3d": (("manifold3d",), _manifold3d),
    "triangle": (("triangle", "numpy"), _triangle),
    "trimesh+shapely": (("trimesh", "shapely", "pykdtree"), _trimesh_shapely),
    "xatlas": (("xatlas",), _xatlas),
    "scipy": (("scipy",), _scipy),
    "newton": (("newton", "warp-lang"), _newton),
}


def pinned_versions(path: Path = CONSTRAINTS) -> dict[str, str]:
    """``{normalised name: version}`` of the ``name==version`` lines of a constraints file."""
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[_norm(name)] = version.strip()
    return pins


def _norm(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def versions(dists: tuple[str, ...]) -> str:
    """``name installed (pinned P)`` for each distribution, for messages."""
    pins = pinned_versions()
    parts = []
    for d in dists:
        try:
            have = metadata.version(d)
        except metadata.PackageNotFoundError:
            have = "not installed"
        parts.append(f"{d} {have} (constraints.txt pins {pins.get(_norm(d), 'nothing')})")
    return ", ".join(parts)


def differences(recorded: dict, now: dict, rtol: float = 1e-6, atol: float = 1e-7) -> list[str]:
    """What differs between two summaries: names of changed entries with a short reason."""
    out = []
    for name in sorted(set(recorded) | set(now)):
        a, b = recorded.get(name), now.get(name)
        if a is None or b is None:
            out.append(f"{name}: {'new' if a is None else 'gone'}")
        elif isinstance(a, float) or isinstance(b, float):
            if not np.isclose(a, b, rtol=rtol, atol=atol):
                out.append(f"{name}: {a!r} -> {b!r}")
        elif a["shape"] != b["shape"]:
            out.append(f"{name}: shape {a['shape']} -> {b['shape']}")
        elif "sha256" in a:
            if a["sha256"] != b["sha256"]:
                out.append(f"{name}: integer values changed")
        else:
            for key in ("mean", "std", "min", "max", "head"):
                if not np.allclose(a[key], b[key], rtol=rtol, atol=atol):
                    out.append(f"{name}: {key} changed by up to "
                               f"{np.abs(np.subtract(a[key], b[key])).max():.3g}")
                    break
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args != ["--write"]:
        print("usage: python tests/fingerprints.py --write   (records tests/fingerprints.json)", file=sys.stderr)
        return 2
    record = {}
    for name, (dists, make) in FINGERPRINTS.items():
        record[name] = {"versions": {d: metadata.version(d) for d in dists}, "summary": make()}
        print(f"{name}: {versions(dists)}")
    tmp = RECORD.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(RECORD)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    raise SystemExit(main())

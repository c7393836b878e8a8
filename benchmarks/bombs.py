"""Inputs made to exhaust memory or time, each read as a user's file would be: the seconds until it is refused and
the message it is refused with (target: every one refused within 2 s, with a message naming what is wrong).

    python benchmarks/bombs.py

Bombs: a control point 1e9 cm away, an arc of radius 1e9 cm, a vertex at y = 1e8 cm (native patterns); a
GarmentCode file with ``units_in_meter: 1e-7``; a DXF piece of 20,000 boundary and 20,000 turn points; an EXR
whose metadata claims 16384^2 pixels; a pipeline folder whose generator config asks for 65536 channels; JSON
nested 100,000 deep.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _native(folder: Path, edit) -> Path:
    from diffgi.garment import templates
    from diffgi.garment.io.native import pattern_to_dict

    d = pattern_to_dict(templates.make("skirt"))
    edit(d)
    path = folder / "bomb.json"
    path.write_text(json.dumps(d))
    return path


def _control(d):
    d["panels"][0]["edges"][0] = {"kind": "quadratic", "controls": [[1e9, 1e9]], "arc": None}


def _radius(d):
    d["panels"][0]["edges"][0] = {"kind": "arc", "controls": [], "arc": [1e9, True, False]}


def _vertex(d):
    d["panels"][0]["vertices"][1] = [d["panels"][0]["vertices"][1][0], 1e8]


def bombs(folder: Path) -> list[tuple[str, object]]:
    """``(what, read)`` pairs: ``read()`` reads the bomb as the app or the CLI would."""
    from diffgi.garment.io import load_any

    out = []
    for name, edit in (("control point 1e9 cm away", _control), ("arc radius 1e9 cm", _radius),
                       ("vertex at y = 1e8 cm", _vertex)):
        sub = folder / name.replace(" ", "_")
        sub.mkdir()
        path = _native(sub, edit)
        out.append((f"native: {name}", lambda p=path: load_any(p)))
    spec = json.loads((REPO / "tests" / "data" / "patterns" / "neurips21_tee_specification.json").read_text())
    spec["properties"]["units_in_meter"] = 1e-7
    (folder / "units.json").write_text(json.dumps(spec))
    out.append(("GarmentCode/NeurIPS'21: units_in_meter 1e-7", lambda: load_any(folder / "units.json")))
    dxf, exr, pipe = _dxf(folder), _exr(folder), _pipeline(folder)
    out.append(("DXF: 20,000 boundary and 20,000 turn points", lambda: load_any(dxf)))
    out.append(("EXR: metadata claims 16384^2 pixels", lambda: _load_gi(exr)))
    out.append(("pipeline: generator config of 65536 channels", lambda: _load_pipeline(pipe)))
    (folder / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    out.append(("JSON nested 100,000 deep", lambda: load_any(folder / "deep.json")))
    return out


def _dxf(folder: Path) -> Path:
    sys.path.insert(0, str(REPO / "tests" / "diffgi" / "garment"))
    from dxf_corpus import crowded_piece

    return crowded_piece(folder / "bomb.dxf", 20_000)


def _exr(folder: Path) -> Path:
    import OpenImageIO as oiio

    from diffgi import load_mesh, mesh_to_gi
    from diffgi.geometry_image import META_ATTRIBUTE

    seed = folder / "seed.exr"
    mesh_to_gi(load_mesh(REPO / "resources" / "examples" / "skirt.obj"), resolution=64).save(seed)
    inp = oiio.ImageInput.open(str(seed))
    spec, pixels = inp.spec(), inp.read_image(format=oiio.FLOAT)
    inp.close()
    meta = json.loads(spec.getattribute(META_ATTRIBUTE))
    meta["resolution"] = 16384
    spec.attribute(META_ATTRIBUTE, json.dumps(meta))
    out = oiio.ImageOutput.create(str(folder / "bomb.exr"))
    out.open(str(folder / "bomb.exr"), spec)
    out.write_image(pixels)
    out.close()
    return folder / "bomb.exr"


def _load_gi(path: Path):
    from diffgi.geometry_image import GeometryImage

    return GeometryImage.load(path)


def _pipeline(folder: Path) -> Path:
    sys.path.insert(0, str(REPO / "tests"))
    from helpers import tiny_drape_pipeline

    root = folder / "pipe"
    tiny_drape_pipeline().save_pretrained(root)
    cfg = root / "generator" / "config.json"
    d = json.loads(cfg.read_text())
    d["channels"] = [65536] * len(d["channels"])
    cfg.write_text(json.dumps(d))
    return root


def _load_pipeline(path: Path):
    from diffgi.pipeline import DrapePipeline

    return DrapePipeline.from_pretrained(path)


def main() -> int:
    import resource

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for what, read in bombs(Path(tmp)):
            t = time.perf_counter()
            try:
                read()
                outcome = "ACCEPTED"
            except (ValueError, FileNotFoundError, OSError) as exc:
                outcome = str(exc).replace(tmp, "").strip()
            except BaseException as exc:  # noqa: BLE001 - what this looks for
                outcome = f"RAW {type(exc).__name__}: {exc}"
            rows.append((what, time.perf_counter() - t, outcome))
        shutil.rmtree(tmp, ignore_errors=True)
    print("| bomb | seconds to refuse | message |")
    print("|---|---|---|")
    for what, secs, outcome in rows:
        print(f"| {what} | {secs:.2f} | {outcome[:160]} |")
    print(f"\npeak memory of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    raise SystemExit(main())

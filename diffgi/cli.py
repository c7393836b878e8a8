"""The ``diffgi`` command line.

    diffgi convert MESH OUT.exr [--resolution 256] [--preview PNG]
    diffgi convert MESH_DIR OUT_DIR [--preview PNG_DIR]     (a progress bar, one EXR per mesh)
    diffgi extract GI.exr OUT.obj [--eps 1e-5]              (differentiable marching squares)
    diffgi drape PATTERN OUT.obj [--weights DIR] [--sample [--steps N] [--seed S]] [--gi OUT.exr]
    diffgi drape PATTERN OUT.obj --physics [--reset]        (Newton cloth from the arrangement, a progress bar)
    diffgi arrange PATTERN OUT.json [--reset]               (a placement on the body for every panel)
    diffgi generate --label NAME OUT.obj   |   diffgi generate --image FRONT.png OUT.obj
    diffgi generate --label NAME --by-pattern OUT.obj      (a design of the family, draped; OUT.pattern.json too)
    diffgi info PATTERN [--json] [--size S]                 (what a pattern file holds; no model is loaded)

``drape`` reads a native pattern, a GarmentCode specification or a DXF-AAMA
file (told apart by content) and drapes it with the shipped weights (or
``--weights``), or with ``--physics`` by the Newton cloth engine from its
arrangement on the mannequin (GarmentCode and NeurIPS'21 specifications on
GarmentCode's average body, which they were drafted on); either way it prints
the drape's plausibility report. ``arrange`` writes the pattern with a placement for every panel
(panels placed in the file keep theirs unless ``--reset``); ``generate`` makes a garment from a family name or a
front view (a normal map or a shaded render), its OBJ groups named after the panels of the garment's class.

Errors are one line on stderr and exit code 2; no partial output is left.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import NoReturn

from diffgi.charts import CHART_MODES
from diffgi.geometry_image import TSDF_METHODS


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse's default code)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="diffgi", description="Differentiable geometry images for garments.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    conv = sub.add_parser("convert", help="convert meshes with UVs into DiffGI geometry images (EXR)")
    conv.add_argument("mesh", type=Path, help="a mesh file (OBJ, PLY, GLB, ...) or a folder of them")
    conv.add_argument("out", type=Path, help="output EXR file, or a folder in folder mode")
    conv.add_argument("--resolution", type=int, default=256, help="working resolution (power of two, 64-1024)")
    conv.add_argument("--base-resolution", type=int, default=1024, help="sampling grid (default 1024)")
    conv.add_argument("--tsdf", choices=TSDF_METHODS, default="exact", help="TSDF method (default exact)")
    conv.add_argument("--charts", choices=CHART_MODES, default="auto", help="chart source (default auto)")
    conv.add_argument("--preview", type=Path, help="PNG picture of the result (a folder in folder mode)")
    conv.add_argument("--overwrite", action="store_true", help="folder mode: redo existing outputs")
    ext = sub.add_parser("extract", help="extract the mesh of a geometry image (marching squares) as OBJ")
    ext.add_argument("gi", type=Path, help="a geometry image EXR")
    ext.add_argument("out", type=Path, help="output OBJ (v, vt, one g per chart)")
    ext.add_argument("--eps", type=float, default=1e-5, help="regulariser of the crossing formula")
    drp = sub.add_parser("drape", help="drape a sewing pattern with the learned model (OBJ with UVs and panels)")
    drp.add_argument("pattern", type=Path, help="native pattern JSON, GarmentCode specification or DXF-AAMA")
    drp.add_argument("out", type=Path, help="output OBJ (pattern-cm UVs, one g per panel)")
    drp.add_argument("--weights", type=Path, help="a DrapePipeline folder (default: the shipped weights)")
    drp.add_argument("--steps", type=int, help="sampler steps (default: the pipeline's; implies --sample)")
    drp.add_argument("--seed", type=int, default=0, help="the noise seed of a sampled drape")
    drp.add_argument("--sample", action="store_true",
                     help="sample the generator (--seed, --steps) even where the pipeline drapes by its student")
    drp.add_argument("--no-weld", action="store_true", help="keep the panels apart (no seam welding)")
    drp.add_argument("--no-collide", action="store_true",
                     help="keep the generator's positions where they fall inside the mannequin")
    drp.add_argument("--decoded-boundary", action="store_true", help="use the decoded TSDF, not the pattern's")
    drp.add_argument("--relax", type=int, help="steps of isometric relax after welding (default: the pipeline's)")
    drp.add_argument("--gi", type=Path, help="also write the geometry image (EXR)")
    drp.add_argument("--size", help="the size to drape from a graded DXF file (default: its sample size)")
    drp.add_argument("--physics", action="store_true",
                     help="drape with the Newton cloth engine from the arrangement (slow: tens of seconds)")
    drp.add_argument("--reset", action="store_true", help="with --physics: arrange every panel from scratch")
    arr = sub.add_parser("arrange", help="give every panel a place on the mannequin; writes a native pattern")
    arr.add_argument("pattern", type=Path, help="native pattern, project (.dgs), GarmentCode/NeurIPS'21 or DXF")
    arr.add_argument("out", type=Path, help="output native pattern JSON")
    arr.add_argument("--reset", action="store_true", help="ignore the placements in the file")
    arr.add_argument("--size", help="the size to read from a graded DXF file (default: its sample size)")
    gen = sub.add_parser("generate", help="generate a garment from a family name or a front-view normal map")
    what = gen.add_mutually_exclusive_group(required=True)
    what.add_argument("--label", help="a garment family (shipped: dress, hoodie, jumpsuit, skirt, top, trousers)")
    what.add_argument("--image", type=Path, help="a front view in the project's camera: a normal map or a shaded "
                      "render (RGB PNG; see resources/examples/images)")
    gen.add_argument("out", type=Path, help="output OBJ")
    gen.add_argument("--weights", type=Path, help="a pipeline folder (default: the shipped weights)")
    gen.add_argument("--steps", type=int)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--guidance", type=float, help="classifier-free guidance scale")
    gen.add_argument("--tries", type=int, help="draw up to N samples (seeds S, S+1, ...) and keep the first whole one "
                     "(default: the weights' own; 2 designs with --by-pattern)")
    gen.add_argument("--by-pattern", action="store_true", help="with --label: draw a sewing pattern of the family "
                     "from the design space and drape it with the drape model (writes OUT.pattern.json beside it)")
    inf = sub.add_parser("info", help="what a pattern file holds: format, units, sizes, panels, seams, warnings")
    inf.add_argument("pattern", type=Path, help="native pattern, project (.dgs), GarmentCode/NeurIPS'21 or DXF")
    inf.add_argument("--json", action="store_true", help="one JSON object instead of text")
    inf.add_argument("--size", help="the size to read from a graded DXF file (default: its sample size)")
    return parser


def _info(args: argparse.Namespace) -> int:
    import json

    from diffgi.garment.io.info import info, text_lines

    d = info(args.pattern, args.size)
    print(json.dumps(d) if args.json else "\n".join(text_lines(args.pattern.name, d)))
    return 0


def _check_obj(out: Path) -> None:
    if out.suffix.lower() != ".obj":
        raise ValueError(f"{out}: give an .obj output file")
    out.parent.mkdir(parents=True, exist_ok=True)


def _report(result, out: Path) -> str:
    t = result.timings
    return (f"{len(result.mesh.verts_v3)} vertices, {len(result.mesh.faces_f3)} faces, "
            f"{len(result.mesh.group_names)} panels in {t.get('total', 0.0) * 1e3:.0f} ms -> {out}")


class _Stage:
    """One line on stderr while a long stage runs (``diffgi: loading the drape model ...``), ended by its time.

    Shown only on a terminal: a piped or captured stderr keeps the one-line errors it is read for.
    """

    def __init__(self, what: str, stream=None) -> None:
        self.what, self.stream = what, stream if stream is not None else sys.stderr

    def __enter__(self) -> _Stage:
        self.shown = bool(getattr(self.stream, "isatty", lambda: False)())
        if self.shown:
            self.stream.write(f"diffgi: {self.what} ...")
            self.stream.flush()
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if self.shown:
            end = f" {time.perf_counter() - self.t0:.1f} s" if kind is None else " failed"
            self.stream.write(end + "\n")
            self.stream.flush()


def _checked_counts(args: argparse.Namespace) -> None:
    """The sampler steps and relax steps asked for, checked before anything is loaded."""
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"steps must be at least 1, got {args.steps}")
    if getattr(args, "relax", None) is not None and args.relax < 0:
        raise ValueError(f"relax must be >= 0 steps, got {args.relax}")
    if getattr(args, "tries", None) is not None and not 1 <= args.tries <= 100:
        raise ValueError(f"tries must be 1 to 100 samples, got {args.tries}")


def _drape(args: argparse.Namespace) -> int:
    from diffgi.garment.io import read_any

    _check_obj(args.out)
    got = read_any(args.pattern, args.size)  # the input is read and checked before torch or any weights load
    pattern = got.pattern
    if args.physics:
        return _drape_physics(args, pattern, _body_for(got.format))
    from diffgi.pipeline_config import read_config

    _checked_counts(args)
    folder = _weights_folder(args.weights, "drape")
    read_config(folder, "DrapePipeline")
    with _Stage("loading the drape model"):
        from diffgi.garment.quality import plausibility
        from diffgi.obj_io import write_obj
        from diffgi.pipeline import DrapePipeline

        pipe = DrapePipeline.from_pretrained(folder)
    with _Stage(f"draping {len(pattern.panels)} panels"):
        sample = args.sample or args.steps is not None or not pipe.config.use_student
        result = pipe(pattern, seed=args.seed, steps=args.steps, exact_boundary=not args.decoded_boundary,
                      weld=not args.no_weld, collide=not args.no_collide, relax=args.relax, student=not sample)
    how = f"seed {args.seed}" if sample else "by the student"
    write_obj(args.out, result.mesh, comment=f"diffgi drape {args.pattern.name} {how}")
    if args.gi is not None:
        result.gi.save(args.gi)
    print(f"{args.pattern.name}: " + _report(result, args.out))
    print("\n".join("  " + line for line in plausibility(result.mesh, collider=pipe.collider).lines()))
    return 0


def _weights_folder(weights: Path | None, default: str) -> Path:
    """``--weights``, or the shipped weights' ``default`` folder, found without importing torch."""
    from diffgi.paths import default_weights

    return weights if weights is not None else default_weights() / default


def _drape_physics(args: argparse.Namespace, pattern, measurements) -> int:
    from tqdm import tqdm

    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import drape
    from diffgi.garment.quality import plausibility
    from diffgi.obj_io import write_obj

    arranged = auto_arrange(pattern, measurements, reset=args.reset).pattern
    body = mannequin(measurements)
    with tqdm(total=100, desc=f"drape {args.pattern.name}", unit="%", leave=False) as bar:
        def progress(f: float) -> None:
            bar.update(round(100 * f) - bar.n)

        result = drape(arranged, body, progress=progress)
    mesh = result.to_uvmesh()
    write_obj(args.out, mesh, comment=f"diffgi drape --physics {args.pattern.name}")
    s = result.stats
    print(f"{args.pattern.name}: {s['particles']} particles, {s['frames']} frames "
          f"({'settled' if s['settled'] else 'not settled'}) in {s['total_s']:.1f} s -> {args.out}")
    print("\n".join("  " + line for line in plausibility(mesh, body, result.seam_gap).lines()))
    return 0


def _body_for(kind: str):
    """The body to arrange and drape a pattern of format ``kind`` on (:func:`diffgi.garment.body.drafted_on`)."""
    from diffgi.garment.body import drafted_on
    from diffgi.garment.templates import Body

    return drafted_on(kind) or Body()


def _arrange(args: argparse.Namespace) -> int:
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.io import read_any
    from diffgi.garment.io.native import save_pattern

    if args.out.suffix.lower() != ".json":
        raise ValueError(f"{args.out}: give a .json output file (a native pattern)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    got = read_any(args.pattern, args.size)
    pattern = got.pattern
    t = time.perf_counter()
    arranged = auto_arrange(pattern, _body_for(got.format), reset=args.reset)
    ms = (time.perf_counter() - t) * 1e3
    save_pattern(args.out, arranged.pattern)
    for name in arranged.pattern.panel_names:
        r = arranged.roles[name]
        what = " ".join(x for x in (r.side, r.face, r.part) if x)
        print(f"  {name}: {what} -> {arranged.points[name]}")
    print(f"{args.pattern.name}: {len(pattern.panels)} panels arranged in {ms:.0f} ms -> {args.out}")
    return 0


def _generate(args: argparse.Namespace) -> int:
    from diffgi.pipeline_config import read_config

    _check_obj(args.out)
    _checked_counts(args)
    if args.by_pattern:
        return _generate_by_pattern(args)
    kind = "label" if args.label is not None else "image"
    image = _read_rgb(args.image) if kind == "image" else None  # the input first, then the weights' config
    folder = _weights_folder(args.weights, kind)
    config = read_config(folder, "LabelPipeline" if kind == "label" else "ImagePipeline")
    if kind == "label":
        config.check_label(args.label)
    what = f"label {args.label}" if kind == "label" else f"image {args.image.name}"
    with _Stage(f"loading the {kind} model"):
        from diffgi.obj_io import write_obj
        from diffgi.pipeline import ImagePipeline, LabelPipeline

        pipe = (LabelPipeline if kind == "label" else ImagePipeline).from_pretrained(folder)
    with _Stage(f"generating from the {kind}"):
        result = pipe(args.label if kind == "label" else image, args.seed, args.steps, args.guidance,
                      tries=args.tries)
    write_obj(args.out, result.mesh, comment=f"diffgi generate {what} seed {args.seed}")
    source = result.gi.meta.source
    _, paren, notes = source.partition(" (")  # an image's best-fitting class, which of the tries was kept
    print(f"{what}{' (' + notes if paren else ''}: " + _report(result, args.out))
    faults = pipe.faults(result)
    if faults:
        from diffgi.label_by_pattern import design_families

        hint = ", or --by-pattern (a sewing pattern of the family, draped)" if kind == "label" and \
            args.label in design_families() else ""
        print(f"note: not yet a whole garment: {'; '.join(faults)}; try another --seed or more --tries{hint}")
    return 0


def _generate_by_pattern(args: argparse.Namespace) -> int:
    """``generate --label FAMILY --by-pattern``: a design of the family, draped (:mod:`diffgi.label_by_pattern`)."""
    from diffgi.label_by_pattern import design_families
    from diffgi.pipeline_config import read_config

    if args.label is None:
        raise ValueError("--by-pattern makes a garment of a family: give --label FAMILY, not --image")
    if args.label not in design_families():
        raise ValueError(f"no designs of family {args.label!r}; choose one of {', '.join(design_families())}")
    if args.guidance is not None:
        raise ValueError("--guidance is for the label and image models; --by-pattern drapes with the drape model")
    folder = _weights_folder(args.weights, "drape")
    read_config(folder, "DrapePipeline")
    pattern_out = args.out.with_suffix(".pattern.json")
    with _Stage("loading the drape model"):
        from diffgi.free_pipelines import garment_faults
        from diffgi.garment.io.native import save_pattern
        from diffgi.garment.quality import plausibility
        from diffgi.garment_regions import GarmentRegions
        from diffgi.label_by_pattern import garment_by_pattern
        from diffgi.obj_io import write_obj
        from diffgi.paths import default_weights
        from diffgi.pipeline import DrapePipeline

        pipe = DrapePipeline.from_pretrained(folder)
        regions = GarmentRegions.load(default_weights() / "label")  # the shipped shape test, where it is
    tries = 2 if args.tries is None else args.tries
    with _Stage(f"designing and draping a {args.label}"):
        made = garment_by_pattern(pipe, args.label, args.seed, tries, regions)
    write_obj(args.out, made.result.mesh, comment=f"diffgi generate label {args.label} by pattern, design {made.seed}")
    save_pattern(pattern_out, made.pattern)
    _, _, notes = made.result.gi.meta.source.partition(" (")
    print(f"label {args.label} by pattern ({notes}: " + _report(made.result, args.out) + f"; pattern -> {pattern_out}")
    print("\n".join("  " + line for line in plausibility(made.result.mesh, collider=pipe.collider).lines()))
    faults = garment_faults(made.result, regions)
    if faults:
        print(f"note: not yet a whole garment: {'; '.join(faults)}; try another --seed or more --tries")
    return 0


def _read_rgb(path: Path):
    """An ``(H, W, 3)`` uint8 image (alpha dropped); ValueError for grey or unreadable files."""
    import numpy as np
    import OpenImageIO as oiio

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such image")
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise ValueError(f"{path}: not a readable image ({buf.geterror()})")
    px = buf.get_pixels(oiio.UINT8)
    if px.ndim != 3 or px.shape[2] < 3:
        raise ValueError(f"{path}: a {px.shape[2] if px.ndim == 3 else 1}-channel image; give an RGB normal map")
    return np.ascontiguousarray(px[:, :, :3])


def _extract(args: argparse.Namespace) -> int:
    import torch

    from diffgi.dms import extract
    from diffgi.geometry_image import GeometryImage
    from diffgi.obj_io import write_obj

    if args.out.suffix.lower() != ".obj":
        raise ValueError(f"{args.out}: give an .obj output file")
    gi = GeometryImage.load(args.gi)
    mesh = extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position), torch.from_numpy(gi.chart), args.eps)
    if len(mesh.faces_f3) == 0:
        raise ValueError(f"{args.gi}: the geometry image has no inside pixels; nothing to extract")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_obj(args.out, mesh.to_uvmesh(gi.meta.chart_names))
    print(f"{args.gi.name}: {len(mesh.verts_v3)} vertices, {len(mesh.faces_f3)} faces, "
          f"{len(gi.meta.charts)} charts -> {args.out}")
    return 0


def _convert_one(src: Path, out: Path, preview: Path | None, opts: dict) -> str:
    from diffgi.convert import convert_file
    from diffgi.preview import save_preview

    t0 = time.perf_counter()
    gi = convert_file(src, out, **opts)
    if preview is not None:
        save_preview(gi, preview)
    ms = (time.perf_counter() - t0) * 1e3
    return (
        f"{src.name}: {len(gi.meta.charts)} charts, fill {gi.meta.fill_ratio:.1%}, "
        f"{gi.resolution}x{gi.resolution}, {ms:.0f} ms -> {out}"
    )


def _convert(args: argparse.Namespace) -> int:
    opts = {
        "resolution": args.resolution,
        "base_resolution": args.base_resolution,
        "tsdf_method": args.tsdf,
        "charts": args.charts,
    }
    from diffgi.convert import check_resolution, find_meshes

    check_resolution(args.resolution, args.base_resolution)
    if not args.mesh.is_dir():
        if not args.mesh.exists():
            raise FileNotFoundError(f"{args.mesh}: no such mesh file or folder")
        if args.preview is not None and args.preview.suffix.lower() != ".png":
            raise ValueError(f"--preview {args.preview}: give a .png file")
        for target in (args.out, args.preview):
            if target is not None:
                target.parent.mkdir(parents=True, exist_ok=True)
        print(_convert_one(args.mesh, args.out, args.preview, opts))
        return 0
    from tqdm import tqdm

    meshes = find_meshes(args.mesh)
    if not meshes:
        raise ValueError(f"{args.mesh}: no mesh files in this folder")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.preview is not None:
        args.preview.mkdir(parents=True, exist_ok=True)
    failures = 0
    for src in tqdm(meshes, desc="convert", unit="mesh"):
        rel = src.relative_to(args.mesh).with_suffix("")
        out = args.out / rel.with_suffix(".exr")
        if out.exists() and not args.overwrite:
            continue
        out.parent.mkdir(parents=True, exist_ok=True)
        png = None
        if args.preview is not None:
            png = args.preview / rel.with_suffix(".png")
            png.parent.mkdir(parents=True, exist_ok=True)
        try:
            _convert_one(src, out, png, opts)
        except (ValueError, FileNotFoundError, OSError) as exc:
            failures += 1
            tqdm.write(f"diffgi: error: {exc}", file=sys.stderr)
    if failures:
        print(f"diffgi: error: {failures} of {len(meshes)} meshes failed", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    args = _build_parser().parse_args(argv)
    try:
        if args.command == "convert":
            return _convert(args)
        if args.command == "extract":
            return _extract(args)
        if args.command == "drape":
            return _drape(args)
        if args.command == "generate":
            return _generate(args)
        if args.command == "info":
            return _info(args)
        if args.command == "arrange":
            return _arrange(args)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"diffgi: error: {exc}", file=sys.stderr)
        return 2
    return 2


def run(argv: list[str] | None = None) -> NoReturn:
    """The ``diffgi`` command: :func:`main`, then the exit. Once torch is loaded, the process leaves without the
    interpreter's teardown (``os._exit`` after flushing stdout and stderr): every output is written and closed by
    then, and unloading torch's modules took 0.3-0.5 s of a 3 s drape."""
    import os

    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's --help and usage errors
        rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if "torch" not in sys.modules:
        sys.exit(rc)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


if __name__ == "__main__":
    run()

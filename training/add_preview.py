"""Add a trained preview decoder or student to a drape pipeline folder (or replace the one it has).

    python -m training.add_preview runs/preview_decoder/preview resources/weights/drape
    python -m training.add_preview --kind student runs/student/student resources/weights/drape

The decoder (``training/train_preview_decoder.py``; a run folder or a checkpoint gives its EMA weights) is checked
against the pipeline first: it must load as a :class:`~diffgi.models.preview_decoder.PreviewDecoder` of the VAE's
latent channels and give positions at half the pipeline's resolution. It is copied to ``FOLDER/preview/`` and
``pipeline.json`` names it; each file is written atomically, the weights before the config that names them.

A student (``training/train_student.py``) must load as the pipeline's generator class with the generator's own
config (it is run in its place); it goes to ``FOLDER/student/``. ``--half`` stores the weights in float16 (half the
file; loading casts them back to float32).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from diffgi.atomic import atomic_path, write_text_atomic
from diffgi.pipeline_config import CONFIG


def add_preview(preview: str | Path, folder: str | Path, half: bool = False) -> Path:
    """Copy the preview decoder ``preview`` into the drape pipeline ``folder``; returns its new folder.

    Raises:
        FileNotFoundError: no pipeline or no preview decoder there.
        ValueError: a decoder that does not fit the pipeline.
    """
    from diffgi.models.preview_decoder import PreviewDecoder
    from diffgi.pipeline import DrapePipeline
    from training.common.checkpoint import model_folder

    source = model_folder(preview)
    folder = Path(folder)
    pipe = DrapePipeline.from_pretrained(folder, runtime="torch")
    net = PreviewDecoder.from_pretrained(source)
    latent = pipe.vae.ae.decoder.conv_in.in_channels
    want = pipe.config.resolution // 2
    got = pipe.config.resolution // 8 * net.upscale
    if net.config["latent"] != latent or got != want:
        raise ValueError(f"{source}: a preview decoder of {net.config['latent']} latent channels to {got}^2; this "
                         f"pipeline needs {latent} channels to {want}^2")
    return _copy_in(net, source, folder, "preview", half)


def add_student(student: str | Path, folder: str | Path, half: bool = False) -> Path:
    """Copy the student ``student`` into the drape pipeline ``folder``; returns its new folder.

    Raises:
        FileNotFoundError: no pipeline or no student there.
        ValueError: a student that is not the pipeline's generator class with its config.
    """
    from diffgi.pipeline import DrapePipeline
    from training.common.checkpoint import model_folder

    source = model_folder(student)
    folder = Path(folder)
    pipe = DrapePipeline.from_pretrained(folder, runtime="torch")
    net = type(pipe.generator).from_pretrained(source)
    if net.config != pipe.generator.config:
        raise ValueError(f"{source}: a student whose config differs from the pipeline's generator ({net.config} "
                         f"against {pipe.generator.config})")
    return _copy_in(net, source, folder, "student", half)


def _copy_in(net, source: Path, folder: Path, key: str, half: bool) -> Path:
    """``source``'s files (of the loaded ``net``) into ``folder/key``, then ``pipeline.json`` naming them."""
    import torch

    target = folder / key
    target.mkdir(exist_ok=True)
    if half:
        net.save_pretrained(target, dtype=torch.float16)
    else:
        for name in ("model.safetensors", "config.json"):
            with atomic_path(target / name) as tmp:
                shutil.copyfile(source / name, tmp)
    config = json.loads((folder / CONFIG).read_text(encoding="utf-8"))
    config[key] = key
    write_text_atomic(folder / CONFIG, json.dumps(config, indent=1) + "\n")
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.add_preview", description=__doc__.splitlines()[0])
    parser.add_argument("part", type=Path, help="a preview decoder or student: model folder, checkpoint or run")
    parser.add_argument("folder", type=Path, help="the drape pipeline folder")
    parser.add_argument("--kind", choices=("preview", "student"), default="preview", help="what PART is")
    parser.add_argument("--half", action="store_true", help="store the weights in float16 (half the file)")
    args = parser.parse_args(argv)
    try:
        target = (add_preview if args.kind == "preview" else add_student)(args.part, args.folder, args.half)
    except (ValueError, FileNotFoundError) as exc:
        print(f"add_preview: error: {exc}", file=sys.stderr)
        return 2
    print(f"add_preview: {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

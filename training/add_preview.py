"""Add a trained preview decoder to a drape pipeline folder (or replace the one it has).

    python -m training.add_preview runs/preview_decoder/preview resources/weights/drape

The decoder (``training/train_preview_decoder.py``; a run folder or a checkpoint gives its EMA weights) is checked
against the pipeline first: it must load as a :class:`~diffgi.models.preview_decoder.PreviewDecoder` of the VAE's
latent channels and give positions at half the pipeline's resolution. It is copied to ``FOLDER/preview/`` and
``pipeline.json`` names it; each file is written atomically, the weights before the config that names them.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from diffgi.atomic import atomic_path, write_text_atomic
from diffgi.pipeline_config import CONFIG


def add_preview(preview: str | Path, folder: str | Path) -> Path:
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
    target = folder / "preview"
    target.mkdir(exist_ok=True)
    for name in ("model.safetensors", "config.json"):
        with atomic_path(target / name) as tmp:
            shutil.copyfile(source / name, tmp)
    config = json.loads((folder / CONFIG).read_text(encoding="utf-8"))
    config["preview"] = "preview"
    write_text_atomic(folder / CONFIG, json.dumps(config, indent=1) + "\n")
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.add_preview", description=__doc__.splitlines()[0])
    parser.add_argument("preview", type=Path, help="a preview decoder: model folder, checkpoint or training run")
    parser.add_argument("folder", type=Path, help="the drape pipeline folder")
    args = parser.parse_args(argv)
    try:
        target = add_preview(args.preview, args.folder)
    except (ValueError, FileNotFoundError) as exc:
        print(f"add_preview: error: {exc}", file=sys.stderr)
        return 2
    print(f"add_preview: {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

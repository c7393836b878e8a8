"""Assemble a pipeline folder (what ``diffgi drape`` and the app load) from a trained generator and its VAE.

    python -m training.export_pipeline runs/gen_occupancy resources/weights/drape --steps 4
    python -m training.export_pipeline runs/gen_label resources/weights/label --guidance 3 --steps 16

The generator run (or checkpoint) names its VAE and the latent statistics;
the EMA weights are exported. The folder gets ``pipeline.json``, ``vae/`` and
``generator/`` (and ``dino/`` for the image task), written beside the target
and renamed into place, so a failed export leaves the previous one intact.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from diffgi.atomic import atomic_dir
from diffgi.models.gi_tensor import BODY_FRAME
from diffgi.pipeline import DrapePipeline, ImagePipeline, LabelPipeline, PipelineConfig
from training.common.generation import load_generator

PIPELINES = {"occupancy": DrapePipeline, "label": LabelPipeline, "image": ImagePipeline}


def export(run: str | os.PathLike[str], out: str | os.PathLike[str], steps: int = 4, method: str = "euler",
           guidance: float = 1.0, vae: str | os.PathLike[str] | None = None) -> Path:
    """Write the pipeline of a generator run to ``out``; returns ``out``.

    Raises:
        FileNotFoundError: no generator checkpoint or VAE.
        ValueError: a drape generator whose VAE was not trained in the body frame (its drapes would
            have no place on the mannequin), or bad sampler settings.
    """
    gen = load_generator(run, vae)
    frame = gen.info.get("frame", "garment")
    if gen.task == "occupancy" and frame != "body":
        raise ValueError(f"{run}: its VAE learned positions in the {frame!r} frame; a drape pipeline needs a VAE "
                         "trained with data.frame = 'body'")
    center, scale = BODY_FRAME if frame == "body" else ((0.0, 0.0, 0.0), 1.0)
    config = PipelineConfig(task=gen.task, steps=steps, method=method, guidance=guidance, condition=gen.condition,
                            latent_shift=tuple(gen.shift.flatten().tolist()),
                            latent_scale=tuple(gen.scale.flatten().tolist()), labels=tuple(gen.labels.names),
                            resolution=int(gen.info["resolution"]), frame_center=tuple(center), frame_scale=scale)
    cls = PIPELINES[gen.task]
    pipe = cls(gen.vae, gen.model, config, gen.dino) if gen.task == "image" else cls(gen.vae, gen.model, config)
    out = Path(out)
    with atomic_dir(out) as tmp:
        pipe.save_pretrained(tmp)
        cls.from_pretrained(tmp)  # it loads back
    return out


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="export_pipeline", description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a generator run or checkpoint (train_generator)")
    parser.add_argument("out", type=Path, help="the pipeline folder to write")
    parser.add_argument("--steps", type=int, default=4, help="sampler steps the pipeline uses by default")
    parser.add_argument("--method", choices=["euler", "heun"], default="euler")
    parser.add_argument("--guidance", type=float, default=1.0, help="classifier-free guidance (label, image)")
    parser.add_argument("--vae", type=Path, help="the VAE folder, if it moved since training")
    args = parser.parse_args(argv)
    try:
        out = export(args.run, args.out, args.steps, args.method, args.guidance, args.vae)
    except (ValueError, FileNotFoundError) as exc:
        print(f"export_pipeline: error: {exc}", file=sys.stderr)
        return 2
    print(f"export_pipeline: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Assemble a pipeline folder (what ``diffgi drape`` and the app load) from a trained generator and its VAE.

    python -m training.export_pipeline runs/gen_occupancy resources/weights/drape --steps 4
    python -m training.export_pipeline runs/gen_label resources/weights/label --guidance 3 --steps 16
    python -m training.export_pipeline runs/gen_image_design resources/weights/image --steps 16 --guidance 2 \
        --shared-vae resources/weights/vae --half --smooth 20 --relax 40 --tries 4

``--shared-vae resources/weights/vae`` writes the VAE there instead of into the
pipeline folder, so several pipelines of the same VAE ship it once; a folder
that already holds another VAE is an error, never overwritten.

The generator run (or checkpoint) names its VAE and the latent statistics;
the EMA weights are exported. The folder gets ``pipeline.json``, ``vae/`` and
``generator/`` (and ``dino/`` for an image generator on DINOv2 tokens), written beside the target
and renamed into place, so a failed export leaves the previous one intact.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

from diffgi.atomic import atomic_dir
from diffgi.models.gi_tensor import BODY_FRAME
from diffgi.pipeline import DrapePipeline, ImagePipeline, LabelPipeline, PipelineConfig
from training.common.generation import load_generator

PIPELINES = {"occupancy": DrapePipeline, "label": LabelPipeline, "image": ImagePipeline}


def export(run: str | os.PathLike[str], out: str | os.PathLike[str], steps: int = 4, method: str = "euler",
           guidance: float = 1.0, vae: str | os.PathLike[str] | None = None,
           shared_vae: str | os.PathLike[str] | None = None, ensemble: int = 1, relax: int = 0,
           smooth: int = 0, relax_rounds: int = 1, relax_inner: int = 10, relax_anchor: float = 1e-3,
           half: bool = False, tries: int = 1) -> Path:
    """Write the pipeline of a generator run to ``out``; returns ``out``.

    ``ensemble``: a drape pipeline's samples averaged per drape (``PipelineConfig.ensemble``);
    ``relax``: its steps of isometric relax after welding (``PipelineConfig.relax``), in ``relax_rounds``
    rounds with the push-out, ``relax_inner`` conjugate-gradient iterations a step and the pull ``relax_anchor``;
    ``smooth``: its Taubin smoothing iterations before the relax (``PipelineConfig.smooth``).

    ``shared_vae``: a VAE folder outside ``out`` that the pipeline records relative to itself.

    ``half``: store the generator's weights in float16 (half the file); ``tries``: a label or image pipeline's samples
    drawn per call, the first whole one kept (``PipelineConfig.tries``).

    Raises:
        FileNotFoundError: no generator checkpoint or VAE.
        ValueError: ``shared_vae`` already holds a VAE with other weights.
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
                            resolution=int(gen.info["resolution"]), frame_center=tuple(center), frame_scale=scale,
                            untrained=untrained_labels(gen) if gen.task == "label" else (), tries=tries,
                            ensemble=ensemble, relax=relax, smooth=smooth, relax_rounds=relax_rounds,
                            relax_inner=relax_inner, relax_anchor=relax_anchor)
    cls = PIPELINES[gen.task]
    pipe = cls(gen.vae, gen.model, config, gen.dino) if gen.task == "image" else cls(gen.vae, gen.model, config)
    out = Path(out)
    if shared_vae is not None:
        shared_vae = Path(shared_vae)
        if shared_vae.resolve().is_relative_to(out.resolve()):
            raise ValueError(f"--shared-vae {shared_vae} must lie outside the pipeline folder {out}")
        _check_same_vae(shared_vae, gen.vae)
        shared_vae.parent.mkdir(parents=True, exist_ok=True)
    with atomic_dir(out) as tmp:
        pipe.save_pretrained(tmp, shared_vae=shared_vae, generator_dtype=torch.float16 if half else None)
        cls.from_pretrained(tmp)  # it loads back
    return out


def untrained_labels(gen) -> tuple[str, ...]:
    """The classes of a label generator's vocabulary that no row of its latent cache has (held out, or absent from
    the split): the pipeline refuses them. ``()`` when the cache is gone (nothing is known)."""
    from safetensors import safe_open

    from training.latents import TENSORS

    path = Path(gen.info.get("cache", "")) / TENSORS
    if not gen.info.get("cache") or not path.is_file():
        return ()
    with safe_open(str(path), framework="pt") as f:
        counts = torch.bincount(f.get_tensor("label"), minlength=gen.labels.num_classes)
    return tuple(name for name, n in zip(gen.labels.names, counts.tolist(), strict=False) if n == 0)


def _check_same_vae(folder: Path, vae: torch.nn.Module) -> None:
    """Raise a ValueError if ``folder`` holds a VAE whose weights differ from ``vae``'s."""
    weights = folder / "model.safetensors"
    if not folder.exists():
        return
    if not weights.is_file():
        raise ValueError(f"--shared-vae {folder} exists but is not a model folder")
    from safetensors.torch import load_file

    there = load_file(str(weights))
    here = vae.state_dict()
    if there.keys() != here.keys() or any(not torch.equal(there[k], here[k].cpu()) for k in here):
        raise ValueError(f"--shared-vae {folder} holds another VAE than this run's; the pipelines that share it "
                         "would change. Export them all from generators of one VAE, or remove the folder first")


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="export_pipeline", description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a generator run or checkpoint (train_generator)")
    parser.add_argument("out", type=Path, help="the pipeline folder to write")
    parser.add_argument("--steps", type=int, default=4, help="sampler steps the pipeline uses by default")
    parser.add_argument("--method", choices=["euler", "heun"], default="euler")
    parser.add_argument("--guidance", type=float, default=1.0, help="classifier-free guidance (label, image)")
    parser.add_argument("--vae", type=Path, help="the VAE folder, if it moved since training, or one with the same "
                        "encoder (a decoder trained on with train.freeze = 'encoder')")
    parser.add_argument("--shared-vae", type=Path, help="write the VAE to this folder (shared by several pipelines)")
    parser.add_argument("--ensemble", type=int, default=1, help="drape: samples averaged per drape (one batch)")
    parser.add_argument("--relax", type=int, default=0, help="drape: steps of isometric relax after welding (0 none)")
    parser.add_argument("--relax-rounds", type=int, default=1, help="drape: the relax in this many rounds, each "
                        "followed by the push-out of the body")
    parser.add_argument("--relax-inner", type=int, default=10, help="drape: conjugate-gradient iterations a relax step")
    parser.add_argument("--relax-anchor", type=float, default=1e-3, help="drape: the relax's pull toward the decoded "
                        "positions")
    parser.add_argument("--smooth", type=int, default=0, help="drape: Taubin smoothing iterations before the relax")
    parser.add_argument("--half", action="store_true", help="store the generator's weights in float16 (half the file)")
    parser.add_argument("--tries", type=int, default=1, help="label, image: samples drawn per call, the first whole "
                        "one kept")
    args = parser.parse_args(argv)
    try:
        out = export(args.run, args.out, args.steps, args.method, args.guidance, args.vae, args.shared_vae,
                     args.ensemble, args.relax, args.smooth, args.relax_rounds, args.relax_inner, args.relax_anchor,
                     args.half, args.tries)
    except (ValueError, FileNotFoundError) as exc:
        print(f"export_pipeline: error: {exc}", file=sys.stderr)
        return 2
    print(f"export_pipeline: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

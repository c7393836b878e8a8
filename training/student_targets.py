"""The drape student's training targets: what the shipped drape generator samples for every row of a latent cache.

    python -m training.student_targets --cache runs/latents_wide --out runs/student_targets [--shard 0/2]

For each row ``i`` of the cache (a training garment in one layout) the pipeline's generator (ONNX Runtime where it
can) samples the full drape's latent from the row's own condition: the mean of :data:`ENSEMBLE` samples of
:data:`STEPS` Euler steps, their noise from seed ``i`` (``DrapePipeline._noise(i, ENSEMBLE)``), exactly what
``DrapePipeline(pattern, seed=i)`` averages before it decodes. The student (:mod:`training.train_student`) learns
to give that mean in one network evaluation.

``OUT/targets-SSSSS.safetensors`` holds :data:`CHUNK` rows from row ``SSSSS``: ``rows`` ``(n,)`` int64 and ``z``
``(n, 4, h, w)`` float32 normalised latents. Each chunk is written atomically and skipped when present, so the job
resumes where it stopped; ``--shard k/n`` takes every ``n``-th chunk from the ``k``-th, so ``n`` processes share
the work. ``OUT/teacher.json`` records the teacher and its sampler, and a second run against another teacher is
refused.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from training.preview_targets import CHUNK, FILE, chunk_starts, parse_shard

ENSEMBLE = 8  # samples averaged per target (the shipped full drape's ``ensemble``)
STEPS = 4  # Euler steps per sample (the shipped full drape's ``steps``)


def build_chunk(pipe, cache, start: int, ensemble: int = ENSEMBLE, steps: int = STEPS) -> dict[str, torch.Tensor]:
    """The targets of rows ``start .. start + CHUNK``: ``rows`` ``(n,)`` and ``z`` ``(n, 4, h, w)`` (see the module
    docstring)."""
    from diffgi.models.conditioning import pattern_condition

    t = cache.tensors
    stop = min(start + CHUNK, len(cache))
    out = []
    for i in range(start, stop):
        placement = t["placement"][i:i + 1].float() if pipe.config.condition == "tsdf+placement" else None
        cond = pattern_condition(t["cond"][i:i + 1].float(), pipe.config.condition, placement)
        z = pipe._sample(pipe._noise(i, ensemble), {"occupancy": cond.expand(ensemble, -1, -1, -1)}, None, steps)
        out.append(z.mean(0).float())
    return {"rows": torch.arange(start, stop, dtype=torch.int64), "z": torch.stack(out)}


def teacher_record(pipeline: Path | None, ensemble: int, steps: int) -> dict:
    """What identifies the targets' teacher: its generator's SHA-256 and the sampler."""
    from diffgi.paths import default_weights
    from training.latents import file_digest

    folder = Path(pipeline) if pipeline is not None else default_weights() / "drape"
    return {"generator_sha256": file_digest(folder / "generator" / "model.safetensors"), "ensemble": ensemble,
            "steps": steps, "method": "euler"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.student_targets", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, required=True, help="a latent cache folder (training.latents)")
    parser.add_argument("--pipeline", type=Path, default=None, help="the drape pipeline folder (default: shipped)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--shard", default="0/1", help="k/n: this process's share of the chunks")
    parser.add_argument("--threads", type=int, default=1, help="torch / ONNX Runtime intra-op threads")
    args = parser.parse_args(argv)
    try:
        shard = parse_shard(args.shard)
        from safetensors.torch import save_file
        from tqdm import tqdm

        from diffgi.atomic import atomic_path, write_text_atomic
        from diffgi.pipeline import DrapePipeline
        from diffgi.runtime import torch_threads
        from training.latents import load_cache

        cache = load_cache(args.cache)
        pipe = DrapePipeline.from_pretrained(args.pipeline)
        if pipe.config.resolution != cache.meta["resolution"]:
            raise ValueError(f"the cache is at {cache.meta['resolution']}^2, the pipeline at "
                             f"{pipe.config.resolution}^2")
        record = teacher_record(args.pipeline, ENSEMBLE, STEPS)
        args.out.mkdir(parents=True, exist_ok=True)
        known = args.out / "teacher.json"
        if known.is_file() and json.loads(known.read_text()) != record:
            raise ValueError(f"{args.out} holds targets of another teacher ({known}); give another --out")
        write_text_atomic(known, json.dumps(record, indent=1) + "\n")
        todo = [s for s in chunk_starts(len(cache), shard) if not (args.out / FILE.format(s)).is_file()]
        with torch_threads(max(1, args.threads)):
            for start in tqdm(todo, desc=f"student targets {args.shard}", unit="chunk"):
                made = build_chunk(pipe, cache, start)
                with atomic_path(args.out / FILE.format(start)) as tmp:
                    save_file({k: v.contiguous() for k, v in made.items()}, str(tmp))
    except (ValueError, FileNotFoundError) as exc:
        print(f"student_targets: error: {exc}", file=sys.stderr)
        return 2
    print(f"student_targets: {args.out}: {len(list(args.out.glob('targets-*.safetensors')))} chunks")
    return 0


if __name__ == "__main__":
    sys.exit(main())

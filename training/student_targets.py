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

import json
import sys
from pathlib import Path

import torch

from training.preview_targets import CHUNK, run_targets

ENSEMBLE = 8  # samples averaged per target (the shipped full drape's ``ensemble``)
STEPS = 4  # Euler steps per sample (the shipped full drape's ``steps``)


def build_chunk(pipe, cache, start: int, ensemble: int = ENSEMBLE, steps: int = STEPS) -> dict[str, torch.Tensor]:
    """The targets of rows ``start .. start + CHUNK``: ``rows`` ``(n,)`` and ``z`` ``(n, 4, h, w)`` (see the module
    docstring)."""
    stop = min(start + CHUNK, len(cache))
    out = []
    for i in range(start, stop):
        cond = cache.condition(slice(i, i + 1), pipe.config.condition)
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


def _same_teacher(pipe, args) -> None:
    """Record the targets' teacher in ``OUT/teacher.json``, or refuse a folder holding another teacher's."""
    from diffgi.atomic import write_text_atomic

    record = teacher_record(args.pipeline, ENSEMBLE, STEPS)
    known = args.out / "teacher.json"
    if known.is_file() and json.loads(known.read_text()) != record:
        raise ValueError(f"{args.out} holds targets of another teacher ({known}); give another --out")
    write_text_atomic(known, json.dumps(record, indent=1) + "\n")


def main(argv: list[str] | None = None) -> int:
    return run_targets("student_targets", __doc__, argv, build_chunk, _same_teacher)


if __name__ == "__main__":
    sys.exit(main())

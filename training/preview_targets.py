"""The preview decoder's training targets: the shipped VAE decoder's output at half resolution, for two latents of
every row of a latent cache.

    python -m training.preview_targets --cache runs/latents_wide --pipeline resources/weights/drape \\
        --out runs/preview_targets [--shard 0/2]

For each row ``i`` of the cache (a training garment in one layout) two normalised latents are decoded by the
pipeline's decoder (ONNX Runtime where it can), and the decoded positions averaged 2 x 2
(:func:`diffgi.plan_ahead.downsample`, what a ``mesh_resolution = R / 2`` drape meshes):

- ``mean``: the VAE posterior mean (what the generator was trained to reach);
- ``gen``: a one-sample drape of the row's own condition in :data:`STEPS` sampler steps at seed ``i`` (what the
  app's preview decodes).

``OUT/targets-SSSSS.safetensors`` holds :data:`CHUNK` rows from row ``SSSSS``: ``rows`` ``(n,)`` int64, ``mean`` and
``gen`` ``(n, 3, R/2, R/2)`` float16 positions in the VAE's frame, ``z_mean`` and ``z_gen`` ``(n, 4, h, w)``
float32 normalised latents. Each chunk is written atomically and skipped when present, so the job resumes where it
stopped; ``--shard k/n`` takes every ``n``-th chunk from the ``k``-th, so ``n`` processes share the work.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import torch

CHUNK = 50  # rows per file
STEPS = 2  # sampler steps of the ``gen`` latents (the app's preview: diffgi's app.ui.drape_engine.PREVIEW_STEPS)
FILE = "targets-{:05d}.safetensors"


def chunk_starts(rows: int, shard: tuple[int, int]) -> list[int]:
    """The first rows of the chunks shard ``(k, n)`` makes."""
    k, n = shard
    return list(range(0, rows, CHUNK))[k::n]


def parse_shard(text: str) -> tuple[int, int]:
    """``"k/n"`` -> ``(k, n)``.

    Raises:
        ValueError: not two whole numbers with ``0 <= k < n``.
    """
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard {text!r}: give k/n, e.g. 0/2") from None
    if not 0 <= k < n:
        raise ValueError(f"--shard {text!r}: k must be in 0..n-1")
    return k, n


def build_chunk(pipe, cache, start: int) -> dict[str, torch.Tensor]:
    """The targets of rows ``start .. start + CHUNK`` (see the module docstring)."""
    from diffgi.plan_ahead import downsample

    t = cache.tensors
    stop = min(start + CHUNK, len(cache))
    shift, scale = cache.stats()
    r = pipe.config.resolution // 2
    out = {k: [] for k in ("mean", "gen", "z_mean", "z_gen")}
    for i in range(start, stop):
        z_mean = (t["mean"][i:i + 1] - shift) / scale
        cond = cache.condition(slice(i, i + 1), pipe.config.condition)
        z_gen = pipe._sample(pipe._noise(i, 1), {"occupancy": cond}, None, STEPS)
        for name, z in (("mean", z_mean), ("gen", z_gen)):
            x = pipe._decode(z)[:3].numpy()
            out[name].append(torch.from_numpy(downsample(x, r)).to(torch.float16))
            out[f"z_{name}"].append(z[0].float())
    made = {k: torch.stack(v) for k, v in out.items()}
    made["rows"] = torch.arange(start, stop, dtype=torch.int64)
    return made


def run_targets(name: str, doc: str, argv: list[str] | None, build: Callable, check: Callable | None = None) -> int:
    """The command line of a targets job (``--cache --pipeline --out --shard --threads``): every chunk of the shard
    not yet written is made by ``build(pipe, cache, start)`` and written atomically; ``check(pipe, args)`` runs
    first (it may refuse with ``ValueError``). Returns the exit code; an error is one line."""
    parser = argparse.ArgumentParser(prog=f"python -m training.{name}", description=doc.split("\n\n")[0])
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

        from diffgi.atomic import atomic_path
        from diffgi.pipeline import DrapePipeline
        from diffgi.runtime import torch_threads
        from training.latents import load_cache

        cache = load_cache(args.cache)
        pipe = DrapePipeline.from_pretrained(args.pipeline)
        if pipe.config.resolution != cache.meta["resolution"]:
            raise ValueError(f"the cache is at {cache.meta['resolution']}^2, the pipeline at "
                             f"{pipe.config.resolution}^2")
        args.out.mkdir(parents=True, exist_ok=True)
        if check is not None:
            check(pipe, args)
        todo = [s for s in chunk_starts(len(cache), shard) if not (args.out / FILE.format(s)).is_file()]
        with torch_threads(max(1, args.threads)):
            for start in tqdm(todo, desc=f"{name.replace('_', ' ')} {args.shard}", unit="chunk"):
                made = build(pipe, cache, start)
                with atomic_path(args.out / FILE.format(start)) as tmp:
                    save_file({k: v.contiguous() for k, v in made.items()}, str(tmp))
    except (ValueError, FileNotFoundError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{name}: {args.out}: {len(list(args.out.glob('targets-*.safetensors')))} chunks")
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_targets("preview_targets", __doc__, argv, build_chunk)


if __name__ == "__main__":
    sys.exit(main())

"""Train the drape student: UNet-Tiny that gives the full drape's latent in one evaluation.

    python -m training.student_targets --cache runs/latents_wide --out runs/student_targets   (the targets, once)
    python -m training.train_student data.targets=runs/student_targets data.cache=runs/latents_wide
    python -m training.train_student ... --resume                                                (continue)

The shipped drape generator averages :data:`~training.student_targets.ENSEMBLE` samples of
:data:`~training.student_targets.STEPS` Euler steps into one latent (32 network evaluations); the student starts
from the generator's own weights and learns that mean from the pattern's condition alone. It keeps the
generator's contract (``model(x, t, occupancy=...) -> velocity``) and is called once, at ``x = 0`` and ``t = 0``:
one Euler step from zero noise, so the latent it gives is its velocity there (:func:`student_latent`), and a pipeline
runs it with :func:`diffgi.flow.sample` like any generator (one step, zero noise).

The loss is the mean squared difference of the normalised latents to the teacher's mean (``targets``), plus
``loss.data`` times the same to the garment's own latent (the VAE posterior mean of the physics drape). Every
garment whose cache index is a multiple of ``data.val_every`` is held out and scored (the latents' mean squared
difference to the teacher's and to the garment's own, EMA weights); step 0 scores the generator's one-step latent,
the student's starting point. Into ``run.out``: TensorBoard events, a ``checkpoints/step-NNNNNNN/`` folder per
``log.ckpt_every`` steps (resumed bit for bit, as the other trainers), and on the last step ``student/``
(``config.json`` + ``model.safetensors``, the EMA weights) for a pipeline folder (``python -m
training.export_pipeline ... --student RUN/student``).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import torch

from diffgi.models.unet import UNetTiny
from diffgi.runtime import torch_threads
from training.common.batches import step_indices
from training.common.board import Board
from training.common.checkpoint import begin_run, latest_checkpoint, save_checkpoint
from training.common.cli import run_training, training_parser
from training.common.config import load_config
from training.common.schedule import warmup_cosine

DEFAULTS: dict = {
    "run": {"out": "runs/student", "seed": 0, "threads": 2},
    # data.teacher: the drape pipeline folder the targets were sampled by (default: the shipped one)
    "data": {"targets": "runs/student_targets", "cache": "runs/latents_wide", "teacher": "", "val_every": 20},
    "loss": {"data": 0.0},
    "train": {"steps": 2000, "batch_size": 16, "lr": 5e-5, "warmup": 50, "weight_decay": 0.0, "grad_clip": 1.0,
              "ema_decay": 0.995, "stop_at": 0},
    "log": {"every": 25, "val_every": 250, "ckpt_every": 100, "keep": 2},
}


def student_latent(net, occupancy: torch.Tensor) -> torch.Tensor:
    """``(B, 4, h, w)`` the normalised latent a student gives for the conditions ``occupancy`` ``(B, C, R, R)``: its
    velocity at ``x = 0``, ``t = 0`` (one Euler step from zero noise)."""
    b = occupancy.shape[0]
    size = net.config["latent_size"]
    x = torch.zeros(b, net.config["in_channels"], size, size, dtype=occupancy.dtype, device=occupancy.device)
    return net(x, torch.zeros(b, dtype=occupancy.dtype, device=occupancy.device), occupancy=occupancy)


def load_rows(targets: str | Path, cache: str | Path, condition: str) -> dict[str, torch.Tensor]:
    """Every target row: ``rows`` ``(N,)`` cache indices, ``z`` ``(N, 4, h, w)`` the teacher's normalised latents,
    ``data`` the garments' own normalised latents, ``garment`` ``(N,)``, and the cache itself (``cache``).

    Raises:
        FileNotFoundError: no target files, or no latent cache.
        ValueError: targets that do not match the cache or the condition.
    """
    from safetensors.torch import load_file

    from training.latents import load_cache

    files = sorted(Path(targets).glob("targets-*.safetensors"))
    if not files:
        raise FileNotFoundError(f"{targets}: no targets-*.safetensors; make them with python -m "
                                f"training.student_targets")
    c = load_cache(cache)
    parts = [load_file(str(f)) for f in files]
    rows = torch.cat([p["rows"] for p in parts])
    if int(rows.max()) >= len(c):
        raise ValueError(f"{targets}: row {int(rows.max())} is beyond the cache's {len(c)} rows; the targets were "
                         f"made from another cache")
    if condition == "tsdf+placement" and "placement" not in c.tensors:
        raise ValueError(f"{cache}: no placement maps, which the teacher's condition {condition!r} needs")
    shift, scale = c.stats()
    return {"rows": rows, "z": torch.cat([p["z"] for p in parts]), "data": (c.tensors["mean"][rows] - shift) / scale,
            "garment": c.tensors["garment"][rows], "cache": c}


def conditions(rows: dict, idx: torch.Tensor, condition: str) -> torch.Tensor:
    """``(B, C, R, R)`` the generator's condition of the target rows ``idx``."""
    return rows["cache"].condition(rows["rows"][idx], condition)


def learning_rate(cfg: dict, step: int) -> float:
    """Linear warm-up to ``train.lr``, then cosine decay to a hundredth of it at ``train.steps``."""
    t = cfg["train"]
    return warmup_cosine(t["lr"], t["warmup"], t["steps"], step, 0.01)


@torch.no_grad()
def validate(net, rows: dict, idx: torch.Tensor, condition: str) -> dict[str, float]:
    """The held-out rows' mean squared latent difference to the teacher's mean (``teacher``) and to the garments'
    own latents (``data``)."""
    sums = {"teacher": 0.0, "data": 0.0}
    for start in range(0, len(idx), 16):
        b = idx[start:start + 16]
        z = student_latent(net, conditions(rows, b, condition))
        sums["teacher"] += float(((z - rows["z"][b]) ** 2).mean(dim=(1, 2, 3)).sum())
        sums["data"] += float(((z - rows["data"][b]) ** 2).mean(dim=(1, 2, 3)).sum())
    return {k: v / max(1, len(idx)) for k, v in sums.items()}


def teacher_of(cfg: dict) -> tuple[Path, str]:
    """The drape pipeline folder whose generator the student starts from (``data.teacher``, default the shipped
    one) and its condition (``pipeline.json``'s ``condition``).

    Raises:
        FileNotFoundError: no ``pipeline.json`` there.
        ValueError: one of another pipeline, or not valid.
    """
    from diffgi.paths import default_weights
    from diffgi.pipeline_config import read_config

    given = cfg["data"]["teacher"]
    folder = Path(given) if given else default_weights() / "drape"
    return folder, read_config(folder, "DrapePipeline").condition


def train(cfg: dict, resume: bool = False) -> Path:
    """Run (or resume) the training a resolved config describes; returns the last checkpoint folder."""
    with torch_threads(max(1, int(cfg["run"]["threads"]))):
        return _train(cfg, resume)


def _train(cfg: dict, resume: bool) -> Path:
    from tqdm import tqdm

    out = Path(cfg["run"]["out"])
    t_cfg, log = cfg["train"], cfg["log"]
    torch.manual_seed(cfg["run"]["seed"])
    folder, condition = teacher_of(cfg)
    net = UNetTiny.from_pretrained(folder / "generator").train()
    rows = load_rows(cfg["data"]["targets"], cfg["data"]["cache"], condition)
    held = rows["garment"] % cfg["data"]["val_every"] == 0
    train_idx, val_idx = torch.nonzero(~held)[:, 0], torch.nonzero(held)[:, 0]
    opt, ema, start, stop, resumed = begin_run(cfg, net, resume)
    print(f"train_student: {len(train_idx)} train rows, {len(val_idx)} held out, from {folder}, "
          + (f"resumed at step {start}" if resumed else "from scratch"), file=sys.stderr)
    board = Board(out / "tb", True)
    bar = tqdm(total=t_cfg["steps"], initial=start, desc="train_student", unit="step")
    w_data = float(cfg["loss"]["data"])
    try:
        if start == 0 and len(val_idx):
            scores = validate(net.eval(), rows, val_idx, condition)
            net.train()
            board.scalars(scores, 0, "val")
            bar.write("step 0 (the generator's one step): held out " + _scores(scores))
        for step in range(start, stop):
            t0 = time.perf_counter()
            b = train_idx[step_indices(len(train_idx), t_cfg["batch_size"], step, cfg["run"]["seed"])]
            lr = learning_rate(cfg, step)
            for group in opt.param_groups:
                group["lr"] = lr
            z = student_latent(net, conditions(rows, b, condition))
            to_teacher = ((z - rows["z"][b]) ** 2).mean()
            to_data = ((z - rows["data"][b]) ** 2).mean()
            total = (1 - w_data) * to_teacher + w_data * to_data
            seen = {"total": float(total.detach()), "teacher": float(to_teacher.detach()),
                    "data": float(to_data.detach())}
            if not math.isfinite(seen["total"]):
                raise FloatingPointError(f"step {step}: the loss is {seen['total']}; lower train.lr")
            opt.zero_grad(set_to_none=True)
            total.backward()
            gnorm = torch.nn.utils.clip_grad_norm_(net.parameters(), t_cfg["grad_clip"])
            opt.step()
            ema.update(net)
            done = step + 1
            if done % log["every"] == 0 or done == stop:
                board.scalars({**seen, "lr": lr,
                               "grad_norm": float(gnorm), "sec_per_step": time.perf_counter() - t0}, done, "train")
                bar.set_postfix(teacher=f"{seen['teacher']:.4f}")
            if len(val_idx) and (done % log["val_every"] == 0 or done == stop):
                scores = validate(ema.model.eval(), rows, val_idx, condition)
                board.scalars(scores, done, "val")
                bar.write(f"step {done}: held out " + _scores(scores))
            if done % log["ckpt_every"] == 0 or done == stop:
                save_checkpoint(out, done, net, opt, ema, cfg, log["keep"])
            bar.update(1)
        if stop == t_cfg["steps"]:
            ema.model.save_pretrained(out / "student")
    finally:
        bar.close()
        board.close()
    return latest_checkpoint(out)


def _scores(scores: dict[str, float]) -> str:
    return ", ".join(f"mse to {k} {v:.4f}" for k, v in scores.items())


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    args = training_parser("train_student", __doc__.splitlines()[0], "student_*.toml").parse_args(argv)
    return run_training("train_student", args, lambda: load_config(DEFAULTS, args.config, args.overrides), train)


if __name__ == "__main__":
    sys.exit(main())

"""Train the preview decoder (:mod:`diffgi.models.preview_decoder`) on the shipped decoder's half-resolution output.

    python -m training.preview_targets --cache runs/latents_wide --out runs/preview_targets     (the targets, once)
    python -m training.train_preview_decoder data.targets=runs/preview_targets data.cache=runs/latents_wide
    python -m training.train_preview_decoder ... --resume                                        (continue)

The targets (:mod:`training.preview_targets`) pair the VAE's raw latents (posterior means and one-sample, few-step
drapes of the same training garments) with the full decoder's positions averaged 2 x 2. The loss is the L1 distance
of the positions over the pixels that become vertices (inside a panel or within ``loss.band`` coarse pixels of one,
from the latent cache's TSDF), plus ``loss.l_grad`` times the L1 distance of their differences to the next pixel
(the drape's shading), plus ``loss.outside`` times the position distance elsewhere; all in metres.

Every garment whose cache index is a multiple of ``data.val_every`` is held out and scored (mean position error in
millimetres over the vertex pixels, EMA weights) by latent kind. Into ``run.out``: TensorBoard events, a
``checkpoints/step-NNNNNNN/`` folder per ``log.ckpt_every`` steps (resumed bit for bit, as the other trainers), and
on the last step ``preview/`` (``config.json`` + ``model.safetensors``, the EMA weights) for a pipeline folder
(``python -m training.export_pipeline ... --preview RUN/preview``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from diffgi.models.preview_decoder import PreviewDecoder
from diffgi.runtime import torch_threads
from training.common.batches import step_indices
from training.common.board import Board
from training.common.checkpoint import begin_run, latest_checkpoint, save_checkpoint
from training.common.cli import run_training, training_parser
from training.common.config import load_config
from training.common.schedule import warmup_cosine

DEFAULTS: dict = {
    "run": {"out": "runs/preview_decoder", "seed": 0, "threads": 2},
    "data": {"targets": "runs/preview_targets", "cache": "runs/latents_wide", "val_every": 20},
    "model": {"widths": [16, 32, 64], "layers": 1, "groups": 8},
    "loss": {"band": 2, "outside": 0.02, "l_grad": 1.0},
    "train": {"steps": 3000, "batch_size": 8, "lr": 2e-3, "warmup": 100, "weight_decay": 0.0, "grad_clip": 1.0,
              "ema_decay": 0.998, "stop_at": 0},
    "log": {"every": 25, "val_every": 250, "ckpt_every": 250, "keep": 2},
}
KINDS = ("mean", "gen")


def load_pairs(targets: str | Path, cache: str | Path, band: int) -> dict[str, torch.Tensor]:
    """Every target row as training pairs: ``z`` ``(N, 4, h, w)`` raw latents, ``x`` ``(N, 3, r, r)`` float16
    positions, ``mask`` ``(N, 1, r, r)`` bool vertex pixels, ``garment`` and ``kind`` ``(N,)`` (index into
    :data:`KINDS`).

    Raises:
        FileNotFoundError: no target files, or no latent cache.
        ValueError: targets that do not match the cache.
    """
    from safetensors.torch import load_file

    from training.latents import load_cache

    files = sorted(Path(targets).glob("targets-*.safetensors"))
    if not files:
        raise FileNotFoundError(f"{targets}: no targets-*.safetensors; make them with python -m "
                                f"training.preview_targets")
    c = load_cache(cache)
    shift, scale = c.stats()
    parts = [load_file(str(f)) for f in files]
    rows = torch.cat([p["rows"] for p in parts])
    if int(rows.max()) >= len(c):
        raise ValueError(f"{targets}: row {int(rows.max())} is beyond the cache's {len(c)} rows; the targets were "
                         f"made from another cache")
    r = parts[0]["mean"].shape[-1]
    inside = F.max_pool2d((c.tensors["cond"][rows].float() > 0).float(), c.meta["resolution"] // r)
    mask = F.max_pool2d(inside, 2 * band + 1, stride=1, padding=band) > 0 if band > 0 else inside > 0
    out: dict[str, list[torch.Tensor]] = {"z": [], "x": [], "mask": [], "garment": [], "kind": []}
    for k, kind in enumerate(KINDS):
        out["z"].append(torch.cat([p[f"z_{kind}"] for p in parts]) * scale + shift)
        out["x"].append(torch.cat([p[kind] for p in parts]))
        out["mask"].append(mask)
        out["garment"].append(c.tensors["garment"][rows])
        out["kind"].append(torch.full((len(rows),), k, dtype=torch.int64))
    return {k: torch.cat(v) for k, v in out.items()}


def preview_loss(pred: torch.Tensor, x: torch.Tensor, mask: torch.Tensor, outside: float,
                 l_grad: float) -> dict[str, torch.Tensor]:
    """The loss terms (metres) of predicted ``(B, 3, r, r)`` positions against the targets ``x`` over ``mask``."""
    d = pred - x.float()
    m = mask.float()
    n = m.sum().clamp_min(1.0) * 3
    pos = (d.abs() * m).sum() / n
    out = (d.abs() * (1 - m)).sum() / ((1 - m).sum().clamp_min(1.0) * 3)
    mx, my = m[..., :, 1:] * m[..., :, :-1], m[..., 1:, :] * m[..., :-1, :]
    grad = (((d[..., :, 1:] - d[..., :, :-1]).abs() * mx).sum() / (mx.sum().clamp_min(1.0) * 3)
            + ((d[..., 1:, :] - d[..., :-1, :]).abs() * my).sum() / (my.sum().clamp_min(1.0) * 3))
    return {"total": pos + outside * out + l_grad * grad, "pos": pos, "outside": out, "grad": grad}


def learning_rate(cfg: dict, step: int) -> float:
    """Linear warm-up to ``train.lr``, then cosine decay to a hundredth of it at ``train.steps``."""
    t = cfg["train"]
    return warmup_cosine(t["lr"], t["warmup"], t["steps"], step, 0.01)


@torch.no_grad()
def validate(net: PreviewDecoder, pairs: dict[str, torch.Tensor], idx: torch.Tensor) -> dict[str, float]:
    """Mean position error (mm) over the vertex pixels of the held-out rows, per latent kind."""
    scores: dict[str, list[float]] = {k: [] for k in KINDS}
    for start in range(0, len(idx), 16):
        b = idx[start:start + 16]
        err = (net(pairs["z"][b]) - pairs["x"][b].float()).norm(dim=1, keepdim=True)  # (B, 1, r, r) metres
        m = pairs["mask"][b]
        for i in range(len(b)):
            scores[KINDS[int(pairs["kind"][b[i]])]].append(float(err[i][m[i]].mean()) * 1000)
    return {f"{k}_mm": sum(v) / len(v) for k, v in scores.items() if v}


def train(cfg: dict, resume: bool = False) -> Path:
    """Run (or resume) the training a resolved config describes; returns the last checkpoint folder."""
    with torch_threads(max(1, int(cfg["run"]["threads"]))):
        return _train(cfg, resume)


def _train(cfg: dict, resume: bool) -> Path:
    from tqdm import tqdm

    out = Path(cfg["run"]["out"])
    t_cfg, l_cfg, log = cfg["train"], cfg["loss"], cfg["log"]
    torch.manual_seed(cfg["run"]["seed"])
    pairs = load_pairs(cfg["data"]["targets"], cfg["data"]["cache"], l_cfg["band"])
    held = pairs["garment"] % cfg["data"]["val_every"] == 0
    train_idx, val_idx = torch.nonzero(~held)[:, 0], torch.nonzero(held)[:, 0]
    m = cfg["model"]
    net = PreviewDecoder(m["widths"], m["layers"], m["groups"]).train()
    opt, ema, start, stop, resumed = begin_run(cfg, net, resume)
    print(f"train_preview_decoder: {len(train_idx)} train pairs, {len(val_idx)} held out, widths {m['widths']}, "
          + (f"resumed at step {start}" if resumed else "from scratch"), file=sys.stderr)
    board = Board(out / "tb", True)
    bar = tqdm(total=t_cfg["steps"], initial=start, desc="train_preview_decoder", unit="step")
    try:
        for step in range(start, stop):
            t0 = time.perf_counter()
            b = train_idx[step_indices(len(train_idx), t_cfg["batch_size"], step, cfg["run"]["seed"])]
            lr = learning_rate(cfg, step)
            for group in opt.param_groups:
                group["lr"] = lr
            terms = preview_loss(net(pairs["z"][b]), pairs["x"][b], pairs["mask"][b], l_cfg["outside"],
                                 l_cfg["l_grad"])
            if not bool(torch.isfinite(terms["total"])):
                raise FloatingPointError(f"step {step}: the loss is {float(terms['total'])}; lower train.lr")
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            gnorm = torch.nn.utils.clip_grad_norm_(net.parameters(), t_cfg["grad_clip"])
            opt.step()
            ema.update(net)
            done = step + 1
            if done % log["every"] == 0 or done == stop:
                scalars = {k: float(v.detach()) * 1000 for k, v in terms.items()}  # millimetres
                board.scalars({**scalars, "lr": lr, "grad_norm": float(gnorm),
                               "sec_per_step": time.perf_counter() - t0}, done, "train")
                bar.set_postfix(pos_mm=f"{scalars['pos']:.2f}")
            if len(val_idx) and (done % log["val_every"] == 0 or done == stop):
                scores = validate(ema.model.eval(), pairs, val_idx)
                board.scalars(scores, done, "val")
                bar.write(f"step {done}: held out " + ", ".join(f"{k} {v:.2f}" for k, v in scores.items()))
            if done % log["ckpt_every"] == 0 or done == stop:
                save_checkpoint(out, done, net, opt, ema, cfg, log["keep"])
            bar.update(1)
        if stop == t_cfg["steps"]:
            ema.model.save_pretrained(out / "preview")
    finally:
        bar.close()
        board.close()
    return latest_checkpoint(out)


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    args = training_parser("train_preview_decoder", __doc__.splitlines()[0], "preview_*.toml").parse_args(argv)
    return run_training("train_preview_decoder", args, lambda: load_config(DEFAULTS, args.config, args.overrides),
                        train)


if __name__ == "__main__":
    sys.exit(main())

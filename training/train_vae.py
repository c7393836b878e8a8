"""Train the DiffGI-VAE on a geometry-image dataset (one CPU, or many GPUs with torchrun).

    python -m training.train_vae --config training/configs/vae_small.toml data.root=data/synthetic
    python -m training.train_vae --config training/configs/vae_small.toml --resume     (continue)
    torchrun --nproc_per_node 8 -m training.train_vae --config training/configs/vae_sd15.toml train.batch_size=4

Settings come from the defaults below, then the TOML file, then ``section.key=value``
overrides (see :mod:`training.common.config`). The loss is
``L_pos + l_tsdf L_tsdf + l_normal L_normal + l_kl L_kl`` (:mod:`diffgi.models.vae_loss`);
``data.boundary = "occupancy"`` trains the binary-mask ablation with the
tessellation in place of DMS. ``train.batch_size`` is per process;
``train.stop_at = N`` ends this session at step ``N`` (with a checkpoint) so a
long schedule can run in slices with ``--resume``; ``train.precision = "bf16"``
runs the networks under bfloat16 autocast (about 2x faster on CPUs with bf16
units and on GPUs; the decoder's output layer and the losses stay float32).
``train.init_from = <checkpoint or model folder>`` starts a new run from those
weights (a checkpoint's EMA ones) with a fresh optimiser, and
``train.freeze = "encoder"`` trains the decoder alone: the latents of the
encoder do not change, so a latent cache and the generators trained on it stay
valid while the decoder improves. ``loss.pos_outside = w`` weighs the
position loss of the dilated background (pixels more than ``loss.pos_band``
outside a chart, in TSDF-over-truncation units) by ``w`` instead of 1, so the
decoder spends its capacity on the pixels that become vertices.
``data.held_out = ["outfit"]`` leaves the garments carrying those tags out of
training and validation (:func:`~training.data.read_split`).

Into ``run.out``: TensorBoard events (losses, learning rate, gradient norm,
validation CD/NC of the EMA weights, pictures of the geometry images and of the
rendered normals of prediction and target), and ``checkpoints/step-NNNNNNN/``
(model and EMA weights as safetensors model folders, optimiser state, RNG,
the resolved config). A resumed run continues bit for bit where it stopped.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from diffgi.models.vae import ENCODER_PREFIXES, LAYOUTS, DiffGIVAE
from diffgi.models.vae_loss import extract_meshes, target_normals, vae_loss
from training import recon
from training.common import distributed
from training.common.batches import StepBatchSampler
from training.common.board import Board, gi_picture, normals_picture
from training.common.checkpoint import latest_checkpoint, load_checkpoint, model_folder, save_checkpoint
from training.common.cli import run_training, training_parser
from training.common.config import load_config
from training.common.ema import EMA
from training.common.schedule import warmup_cosine
from training.data import GIDataset

DEFAULTS: dict = {
    "run": {"out": "runs/vae", "device": "auto", "seed": 0},
    "data": {"root": "data/synthetic", "boundary": "tsdf", "frame": "garment", "rot90": True, "limit": 0,
             "held_out": [], "workers": 0},
    "model": {"layout": "small", "sd15_path": ""},
    "loss": {"l_tsdf": 1.0, "l_normal": 0.1, "l_kl": 1e-6, "render_size": 128, "normal_start": 0,
             "cache_targets": True, "pos_outside": 1.0, "pos_band": 0.6},
    "train": {"steps": 20000, "batch_size": 8, "lr": 1e-4, "weight_decay": 0.0, "warmup": 500,
              "grad_clip": 1.0, "ema_decay": 0.999, "stop_at": 0, "precision": "fp32",
              "init_from": "", "freeze": ""},
    "log": {"every": 50, "image_every": 500, "val_every": 1000, "val_limit": 16, "val_samples": 20000,
            "ckpt_every": 1000, "keep": 3},
}


def build_model(cfg: dict) -> DiffGIVAE:
    """The VAE of a config: random weights, or SD1.5 weights widened to 4 channels."""
    layout, sd15 = cfg["model"]["layout"], cfg["model"]["sd15_path"]
    if layout not in LAYOUTS:
        raise ValueError(f"model.layout {layout!r}: choose one of {', '.join(LAYOUTS)}")
    if sd15:
        if layout != "sd15":
            raise ValueError("model.sd15_path needs model.layout = 'sd15'")
        return DiffGIVAE.from_sd15(sd15)
    return DiffGIVAE(layout)


def frozen_parameters(vae: DiffGIVAE, freeze: str) -> list[torch.nn.Parameter]:
    """Freeze a part of the VAE (``""``: nothing, ``"encoder"``: the encoder and its ``quant_conv``);
    returns the parameters left to train.

    Raises:
        ValueError: another ``freeze`` value.
    """
    if freeze not in ("", "encoder"):
        raise ValueError(f"train.freeze {freeze!r}: choose '' (train everything) or 'encoder'")
    for name, p in vae.named_parameters():
        if freeze == "encoder" and name.startswith(ENCODER_PREFIXES):
            p.requires_grad_(False)
    return [p for p in vae.parameters() if p.requires_grad]


def keep_output_fp32(vae: DiffGIVAE) -> None:
    """Run the decoder's last convolution in float32 under bf16 autocast.

    bf16 keeps ~3 significant digits: at the output that would quantise the
    positions to ~4 mm, which the L1 terms could not see below. The weights
    and their names are unchanged (only the bound ``forward`` is swapped).
    """
    import types

    conv = vae.ae.decoder.conv_out
    plain = type(conv).forward

    def forward(self, x):
        with torch.autocast(x.device.type, enabled=False):
            return plain(self, x.float())

    conv.forward = types.MethodType(forward, conv)


class TargetNormals:
    """The normal maps of the training targets, rendered once per (garment, rotation) and kept (float16).

    Targets never change, so after the first epoch the normal loss renders
    only the predictions. About 0.4 MB per entry at 128^2.
    """

    def __init__(self, size: int, keep: bool = True) -> None:
        self.size, self.keep = size, keep
        self.maps: dict[tuple[int, int], torch.Tensor | None] = {}

    def __call__(self, keys_b2: torch.Tensor, ref_b4rr: torch.Tensor) -> list[torch.Tensor | None]:
        keys = [tuple(int(v) for v in k) for k in keys_b2]
        missing = [b for b, k in enumerate(keys) if k not in self.maps]
        if missing:
            made = target_normals(ref_b4rr[missing].float().cpu(), self.size, "dms")
            found = dict(zip(missing, made, strict=True))
            if not self.keep:
                return [found[b] for b in range(len(keys))]
            for b, m in found.items():
                self.maps[keys[b]] = None if m is None else m.to(torch.float16)
        return [None if self.maps[k] is None else self.maps[k].to(ref_b4rr.device) for k in keys]


def learning_rate(cfg: dict, step: int) -> float:
    """Linear warm-up to ``train.lr``, then cosine decay to a tenth of it at ``train.steps``."""
    t = cfg["train"]
    return warmup_cosine(t["lr"], t["warmup"], t["steps"], step, 0.1)


def _pictures(board: Board, x: torch.Tensor, ref: torch.Tensor, pred: torch.Tensor, boundary: str, step: int,
              tag: str, size: int) -> None:
    board.image(f"{tag}/geometry_image (target | prediction)",
                np.concatenate([gi_picture(x[0]), gi_picture(pred[0])], axis=0), step)
    p = extract_meshes(pred[:1].detach().float().cpu(), recon.extractor_of(boundary))[0]
    r = extract_meshes(ref[:1].float().cpu(), "dms")[0]
    board.image(f"{tag}/normals (target | prediction)",
                np.concatenate([normals_picture(r, size), normals_picture(p, size)], axis=0), step)


def validate(cfg: dict, vae: DiffGIVAE, val: GIDataset, device: torch.device) -> dict[str, float]:
    """Mean reconstruction scores (CD, NC, ...) and L1 terms of ``vae`` on the validation garments."""
    rows, l1 = [], []
    settings = recon.ScoreSettings(samples=cfg["log"]["val_samples"], with_emd=False,
                                   nc_size=cfg["loss"]["render_size"])
    bs = cfg["train"]["batch_size"]
    for start in range(0, len(val), bs):
        items = [val[i] for i in range(start, min(len(val), start + bs))]
        x = torch.stack([a for a, _ in items]).to(device)
        ref = torch.stack([b for _, b in items])
        pred = recon.reconstruct(vae, x)
        l1.append(float((pred - x).abs().mean()))
        rows += recon.score_batch(pred, ref, cfg["data"]["boundary"], settings)
    means = recon.mean_scores(rows)
    return {"CD_1e-3": means["CD (1e-3)"], "NC": means["NC"], "F1": means["F1"], "empty": means["empty"],
            "L1": float(np.mean(l1))}


def train(cfg: dict, resume: bool = False) -> Path:
    """Run (or resume) the training a resolved config describes; returns the last checkpoint folder."""
    ctx = distributed.setup(cfg["run"]["device"])
    out = Path(cfg["run"]["out"])
    t_cfg, l_cfg, log = cfg["train"], cfg["loss"], cfg["log"]
    boundary = cfg["data"]["boundary"]
    torch.manual_seed(cfg["run"]["seed"] + ctx.rank)
    frame = cfg["data"]["frame"]
    held = tuple(cfg["data"]["held_out"])
    train_set = GIDataset(cfg["data"]["root"], "train", boundary, cfg["data"]["limit"], frame=frame, with_keys=True,
                          held_out=held)
    if len(train_set) == 0:
        raise ValueError(f"{cfg['data']['root']}: the train split is empty; make a dataset first")
    val_set = (GIDataset(cfg["data"]["root"], "val", boundary, log["val_limit"], frame=frame, held_out=held)
               if ctx.main else None)
    vae = build_model(cfg).to(ctx.device).train()
    if t_cfg["init_from"]:
        vae.load_state_dict(DiffGIVAE.from_pretrained(model_folder(t_cfg["init_from"])).state_dict())
    trainable = frozen_parameters(vae, t_cfg["freeze"])
    opt = torch.optim.AdamW(trainable, lr=t_cfg["lr"], weight_decay=t_cfg["weight_decay"])
    ema = EMA(vae, t_cfg["ema_decay"])
    start = 0
    found = latest_checkpoint(out) if resume else None
    if found is not None:
        # one process restores the saved RNG exactly; ranks of a world re-seed by rank and step instead
        start = int(load_checkpoint(found, vae, opt, ema, restore_rng=ctx.world == 1)["step"])
        if ctx.world > 1:
            torch.manual_seed(cfg["run"]["seed"] + ctx.rank + 7919 * start)
    if ctx.main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
        fresh = f"from the weights of {t_cfg['init_from']}" if t_cfg["init_from"] else "from scratch"
        where = f"resumed at step {start} from {found}" if found is not None else fresh
        print(f"train_vae: {cfg['model']['layout']} VAE, {boundary}, {len(train_set)} train garments, "
              f"{ctx.world} process(es) on {ctx.device}, {where}", file=sys.stderr)
    if t_cfg["precision"] not in ("fp32", "bf16"):
        raise ValueError(f"train.precision {t_cfg['precision']!r}: choose fp32 or bf16")
    bf16 = t_cfg["precision"] == "bf16"
    if bf16:
        keep_output_fp32(vae)
    model = distributed.wrap(vae, ctx)
    stop = min(t_cfg["steps"], t_cfg["stop_at"]) if t_cfg["stop_at"] > 0 else t_cfg["steps"]
    sampler = StepBatchSampler(len(train_set), t_cfg["batch_size"], start, stop, cfg["run"]["seed"],
                               ctx.rank, ctx.world, cfg["data"]["rot90"])
    # its own generator: making the loader's iterator must not draw from the global RNG (exact resume)
    loader = DataLoader(train_set, batch_sampler=sampler, num_workers=cfg["data"]["workers"],
                        generator=torch.Generator().manual_seed(cfg["run"]["seed"]))
    board = Board(out / "tb", ctx.main)
    from tqdm import tqdm

    bar = tqdm(total=t_cfg["steps"], initial=start, desc="train_vae", unit="step", disable=not ctx.main)
    try:
        targets = TargetNormals(l_cfg["render_size"], l_cfg["cache_targets"])
        for step, (x, ref, keys) in enumerate(loader, start=start):
            t0 = time.perf_counter()
            x, ref = x.to(ctx.device), ref.to(ctx.device)
            lr = learning_rate(cfg, step)
            for group in opt.param_groups:
                group["lr"] = lr
            with torch.autocast(ctx.device.type, dtype=torch.bfloat16, enabled=bf16):
                pred, post = model(x)
            pred = pred.float()
            use_normal = l_cfg["l_normal"] if step >= l_cfg["normal_start"] else 0.0
            terms = vae_loss(pred, x, post, l_cfg["l_tsdf"], use_normal, l_cfg["l_kl"], l_cfg["render_size"],
                             recon.extractor_of(boundary), normal_target=ref, target_extractor="dms",
                             target_maps=targets(keys, ref) if use_normal > 0 else None,
                             pos_outside=l_cfg["pos_outside"], pos_band=l_cfg["pos_band"])
            if not bool(torch.isfinite(terms["total"])):
                raise FloatingPointError(f"step {step}: the loss is {float(terms['total'])}; lower train.lr")
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            gnorm = torch.nn.utils.clip_grad_norm_(trainable, t_cfg["grad_clip"])
            opt.step()
            ema.update(vae)
            done = step + 1
            if done % log["every"] == 0 or done == t_cfg["steps"]:
                scalars = {k: float(v.detach()) for k, v in terms.items()}
                scalars.update(lr=lr, grad_norm=float(gnorm), sec_per_step=time.perf_counter() - t0)
                scalars = distributed.mean_over_ranks(scalars, ctx)
                board.scalars(scalars, done, "train")
                bar.set_postfix(loss=f"{scalars['total']:.4f}", normal=f"{scalars['normal']:.3f}")
            if ctx.main and (done % log["image_every"] == 0 or done == t_cfg["steps"]):
                _pictures(board, x, ref, pred, boundary, done, "train", l_cfg["render_size"])
            if ctx.main and val_set is not None and len(val_set) and (
                    done % log["val_every"] == 0 or done == t_cfg["steps"]):
                board.scalars(validate(cfg, ema.model, val_set, ctx.device), done, "val")
            if ctx.main and (done % log["ckpt_every"] == 0 or done in (t_cfg["steps"], stop)):
                save_checkpoint(out, done, vae, opt, ema, cfg, log["keep"])
            bar.update(1)
        distributed.barrier(ctx)
    finally:
        bar.close()
        board.close()
        distributed.teardown()
    return latest_checkpoint(out)


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    args = training_parser("train_vae", __doc__.splitlines()[0], "vae_*.toml").parse_args(argv)
    return run_training("train_vae", args, lambda: load_config(DEFAULTS, args.config, args.overrides), train)


if __name__ == "__main__":
    sys.exit(main())

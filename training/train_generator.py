"""Train a flow-matching generator on DiffGI-VAE latents (one CPU, or many GPUs with torchrun).

    python -m training.train_generator --task occupancy --config training/configs/gen_occupancy_small.toml
    python -m training.train_generator --task label --config training/configs/gen_label_small.toml --resume
    torchrun --nproc_per_node 8 -m training.train_generator --task image \\
        --config training/configs/gen_image_small.toml model.dino_path=weights/dinov2-large train.batch_size=32

Tasks: ``label`` (LabelDiT, the family as class, label dropout ``train.cond_drop`` for
classifier-free guidance; the image task drops its tokens likewise, the occupancy task never
drops its condition), ``image`` (ImageDiT over the tokens of a frozen local DINOv2,
``model.dino_path``, of the garment's front normal map; ``model.dino_tiny = true`` makes a tiny
random one, saved into the run, for tests; or, with ``model.encoder = "conv"``, over the tokens of
its own small ConvNet, :class:`~diffgi.models.image_encoder.ConvImageEncoder` with
``model.encoder_widths``, trained with it on the normal map or, with probability ``train.photo``,
its photo-like render, :mod:`training.common.image_augment`) and ``occupancy`` (UNet-Tiny over the pattern's TSDF
map, or its ``+-1`` occupancy with ``data.condition = "occupancy"``, or the TSDF and the panels'
placement on the body with ``data.condition = "tsdf+placement"``).

The latents come from the cache in ``data.cache`` (default ``RUN/latents``,
see :mod:`training.latents`); when it is missing and ``data.vae`` names a VAE
it is built first from ``data.root`` (without the garments of the tags in
``data.held_out``, e.g. ``["outfit"]``). Each step draws ``z = mean + s exp(logvar / 2) eps``
(``s = train.latent_noise``, 1: a posterior sample; 0: the posterior mean, the cleaner target where the
VAE's posterior is wide), normalises it with the cache's statistics and takes the flow-matching loss
(:func:`diffgi.flow.flow_loss`). All randomness of a step (which rows,
``eps``, dropped conditions, noise and times) is a function of
``(run.seed, step, rank)``, so a resumed run continues bit for bit.
Settings come from the defaults below, then the TOML file, then
``section.key=value`` overrides; ``train.stop_at = N`` ends the session at step ``N``;
``model.hidden_size``, ``depth``, ``num_heads``, ``patch_size`` (0: the preset's) resize a DiT
preset, e.g. ``model.preset="DiT-S/2" model.patch_size=4`` for DiT-S/4;
``train.init_from = <run or checkpoint>`` starts from another generator's EMA weights
(:func:`~training.common.generation.init_from`: a ``tsdf`` UNet widens to ``tsdf+placement``).

Into ``run.out``: TensorBoard events (loss, learning rate, gradient norm;
pictures of EMA samples decoded by the VAE, geometry images and the normals
of their DMS meshes beside the VAE reconstruction of the condition's garment),
and ``checkpoints/step-NNNNNNN/`` (model and EMA folders, optimiser, config,
and ``generator.json`` + ``labels.json`` + ``latent_stats.json`` for a pipeline).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from diffgi.flow import flow_loss
from diffgi.models.conditioning import DinoEncoder, LabelVocabulary, pattern_condition
from diffgi.models.vae import DiffGIVAE
from diffgi.models.vae_loss import extract_meshes
from training import latents
from training.common import distributed
from training.common.batches import StepBatchSampler
from training.common.board import Board, gi_picture, normals_picture
from training.common.checkpoint import latest_checkpoint, load_checkpoint, model_folder, save_checkpoint
from training.common.cli import run_training, training_parser
from training.common.config import load_config
from training.common.ema import EMA
from training.common.generation import (
    Generator,
    build_generator,
    check_task,
    checkpoint_extras,
    init_from,
    load_dino,
    read_extras,
    tiny_dino_config,
)
from training.common.image_augment import augment
from training.train_vae import learning_rate

DEFAULTS: dict = {
    "run": {"task": "", "out": "runs/gen", "device": "auto", "seed": 0},
    "data": {"cache": "", "vae": "", "root": "data/synthetic", "split": "train", "variants": 1, "seed": 0,
             "limit": 0, "image_size": 224, "condition": "tsdf", "cache_tokens": False, "held_out": [],
             "layout": "stored"},
    "model": {"preset": "", "hidden_size": 0, "depth": 0, "num_heads": 0, "patch_size": 0, "mlp_ratio": 0.0,
              "encoder": "dino", "encoder_widths": [24, 48, 96, 128], "dino_path": "", "dino_tiny": False,
              "dino_size": 224},
    "train": {"steps": 20000, "batch_size": 32, "lr": 1e-4, "weight_decay": 0.0, "warmup": 500, "grad_clip": 1.0,
              "ema_decay": 0.9999, "stop_at": 0, "cond_drop": 0.1, "time_mean": 0.0, "time_std": 1.0,
              "init_from": "", "photo": 0.5, "latent_noise": 1.0},
    "log": {"every": 50, "image_every": 1000, "ckpt_every": 1000, "keep": 3, "samples": 4, "sample_steps": 32,
            "guidance": 1.5, "render_size": 128},
}


def step_generator(seed: int, step: int, rank: int, device: torch.device) -> torch.Generator:
    """The RNG of one step of one rank: a pure function of ``(seed, step, rank)``."""
    state = int(np.random.SeedSequence([seed, step, rank]).generate_state(1, np.uint64)[0] >> 1)
    return torch.Generator(device=device).manual_seed(state)


def prepare_cache(cfg: dict, ctx: distributed.Context) -> latents.LatentCache:
    """The run's latent cache: built first (on the main rank) if missing and ``data.vae`` is given.

    Raises:
        FileNotFoundError: no cache and no ``data.vae``.
        ValueError: a cache built with other settings or another VAE than the config names.
    """
    d = cfg["data"]
    folder = Path(d["cache"] or Path(cfg["run"]["out"]) / "latents")
    if not latents.has_cache(folder):
        if not d["vae"]:
            raise FileNotFoundError(f"data.cache {folder} holds no latent cache; give data.vae=VAE_FOLDER to build it "
                                    f"from data.root, or point data.cache at one (python -m training.latents)")
        if ctx.main:
            latents.build_cache(d["root"], d["vae"], folder, d["split"], d["variants"], d["seed"], d["limit"],
                                d["image_size"], device=str(ctx.device), held_out=tuple(d["held_out"]),
                                layout=d["layout"])
        distributed.barrier(ctx)
    cache = latents.load_cache(folder)
    built = {k: cache.meta.get(k, [] if k != "layout" else "stored") for k in latents.BUILD_KEYS}  # older caches
    differ = [f"data.{k} = {d[k]!r} (cache: {built[k]!r})" for k in latents.BUILD_KEYS if built[k] != d[k]]
    if differ:
        raise ValueError(f"{folder} was built with other settings: {'; '.join(differ)}; match them, or point "
                         f"data.cache at a new folder")
    if d["vae"]:
        weights = model_folder(d["vae"]) / "model.safetensors"
        if weights.is_file() and latents.file_digest(weights) != cache.meta["vae"]["sha256"]:
            raise ValueError(f"{folder} was encoded with the VAE {cache.meta['vae']['folder']}, not data.vae = "
                             f"{d['vae']}; point data.cache at a new folder to re-encode")
    cache.meta["folder"] = str(folder.resolve())
    return cache


def check_encoder(name: str) -> str:
    """``model.encoder`` if it names one: ``dino`` (a frozen DINOv2) or ``conv`` (the DiT's own ConvNet)."""
    if name not in ("dino", "conv"):
        raise ValueError(f"model.encoder = {name!r}: choose 'dino' (a local DINOv2) or 'conv' (trained with the DiT)")
    return name


def prepare_dino(cfg: dict, ctx: distributed.Context) -> tuple[DinoEncoder, Path]:
    """The frozen DINOv2 of the image task and its folder (a tiny random one is made once per run)."""
    m = cfg["model"]
    if m["dino_tiny"]:
        folder = Path(cfg["run"]["out"]) / "dino_tiny"
        if ctx.main and not (folder / "config.json").is_file():
            tmp = folder.with_name(f".dino_tiny.partial-{os.getpid()}")
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(cfg["run"]["seed"])
                DinoEncoder.from_config(tiny_dino_config(m["dino_size"])).model.save_pretrained(str(tmp))
            folder.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, folder)
        distributed.barrier(ctx)
    elif m["dino_path"]:
        folder = Path(m["dino_path"])
    else:
        raise ValueError("the image task needs model.dino_path (a local DINOv2 folder) or model.dino_tiny = true")
    return load_dino(folder, m["dino_size"], ctx.device), folder


class Conditions:
    """The training conditions of the rows of a batch, with the dropout of classifier-free guidance."""

    def __init__(self, cfg: dict, cache: latents.LatentCache, net, dino: DinoEncoder | None,
                 device: torch.device) -> None:
        self.task, self.cache, self.net, self.dino, self.device = cfg["run"]["task"], cache, net, dino, device
        self.drop, self.mode = cfg["train"]["cond_drop"], cfg["data"]["condition"]
        self.photo = cfg["train"]["photo"]
        self.placement = cache.tensors.get("placement") if self.mode == "tsdf+placement" else None
        if self.mode == "tsdf+placement" and (self.placement is None or cache.meta.get("placement_missing", 0)):
            raise ValueError(f"data.condition = 'tsdf+placement' needs a latent cache with the panels' placement "
                             f"for every row; rebuild {cache.meta.get('folder', 'the cache')} with python -m "
                             f"training.latents from a dataset whose garments have pattern.json")
        first = self.placement[:1] if self.placement is not None else None
        pattern_condition(cache.tensors["cond"][:1], self.mode, first)  # a bad data.condition fails before training
        self.tokens = None
        if dino is not None and cfg["data"]["cache_tokens"]:
            images = cache.tensors["image"]  # fixed chunks: the same tokens whatever the run's history
            self.tokens = torch.cat([self._encode(images[i:i + 16]).half().cpu() for i in range(0, len(images), 16)])

    def _encode(self, images_b3ss: torch.Tensor) -> torch.Tensor:
        return self.dino.encode(images_b3ss.to(self.device).float() / 255.0)  # (B, N, C)

    def __call__(self, idx: torch.Tensor, generator: torch.Generator) -> dict[str, torch.Tensor]:
        t = self.cache.tensors
        if self.task == "label":
            return {"labels": self.net.drop_labels(t["label"][idx].to(self.device), self.drop, generator)}
        if self.task == "occupancy":
            placement = self.placement[idx].to(self.device) if self.placement is not None else None
            return {"occupancy": pattern_condition(t["cond"][idx].to(self.device), self.mode, placement)}
        if self.dino is None:  # the network's own encoder: the images go in, the gradient reaches it
            images = augment(t["image"][idx].to(self.device), generator, self.photo)
            return {"images": images, "keep": self.net.keep_mask(len(idx), self.drop, self.device, generator)}
        tokens = self.tokens[idx].to(self.device).float() if self.tokens is not None else self._encode(t["image"][idx])
        return {"tokens": self.net.drop_tokens(tokens, self.drop, generator)}


@torch.no_grad()
def log_pictures(board: Board, gen: Generator, cache: latents.LatentCache, cfg: dict, step: int) -> None:
    """EMA samples, decoded: geometry images and DMS normals (beside the condition's garment, if any)."""
    log, t = cfg["log"], cache.tensors
    k = min(log["samples"], len(cache)) if gen.task != "label" else max(1, log["samples"])
    idx = torch.arange(k)
    if gen.task == "label":
        cond, uncond = gen.conditions(labels=idx % gen.labels.num_classes)
    else:
        cond, uncond = gen.conditions(cond_b1rr=t["cond"][idx], images_b3ss=t["image"][idx],
                                      placement_b3rr=t["placement"][idx] if "placement" in t else None)
    exact = t["cond"][idx].float() if gen.task == "occupancy" else None
    x = gen.decode(gen.sample(cond, uncond, list(range(k)), log["sample_steps"], log["guidance"]), exact)
    size = log["render_size"]
    gis, normals = [gi_picture(g) for g in x], [normals_picture(m, size) for m in extract_meshes(x.float().cpu())]
    if gen.task == "label":
        names = ", ".join(gen.labels.name(int(i)) for i in idx % gen.labels.num_classes)
        board.image(f"samples/geometry_image ({names})", np.concatenate(gis, axis=0), step)
        board.image(f"samples/normals ({names})", np.concatenate(normals, axis=0), step)
        return
    ref = gen.decode(t["mean"][idx].to(gen.device), exact)  # the VAE's reconstruction of each row's garment
    ref_n = [normals_picture(m, size) for m in extract_meshes(ref.float().cpu())]
    board.image("samples/geometry_image (reconstruction | sample)",
                np.concatenate([np.concatenate([gi_picture(r), g], axis=1) for r, g in zip(ref, gis, strict=True)]),
                step)
    board.image("samples/normals (reconstruction above sample)",
                np.concatenate([p for pair in zip(ref_n, normals, strict=True) for p in pair]), step)
    if gen.task == "image":
        board.image("samples/condition (front normals)", np.concatenate(
            [im.permute(1, 2, 0).numpy() for im in t["image"][idx]], axis=1), step)


def _vae_folder(path: str) -> Path:
    try:
        return model_folder(path)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{exc} (the VAE decodes the logged samples; give data.vae=FOLDER)") from exc


def _check_resume(found: Path, task: str, cache: latents.LatentCache) -> None:
    info, names, stats = read_extras(found)
    if info["task"] != task:
        raise ValueError(f"{found} is a generator of the {info['task']} task, not {task}; use another run.out")
    if names != cache.labels:
        raise ValueError(f"label vocabulary mismatch: {found} has {names}, the cache {cache.meta['folder']} has "
                         f"{cache.labels}; resume with the cache it was trained on, or use another run.out")
    if stats != cache.meta["stats"]:
        raise ValueError(f"{found} was trained with other latent statistics than {cache.meta['folder']} holds; "
                         f"resume with the cache it was trained on")


def train(cfg: dict, resume: bool = False) -> Path:
    """Run (or resume) the training a resolved config describes; returns the last checkpoint folder."""
    task = check_task(cfg["run"]["task"])
    ctx = distributed.setup(cfg["run"]["device"])
    out = Path(cfg["run"]["out"])
    t_cfg, log = cfg["train"], cfg["log"]
    if not (isinstance(t_cfg["latent_noise"], (int, float)) and 0.0 <= t_cfg["latent_noise"] <= 1.0):
        raise ValueError(f"train.latent_noise = {t_cfg['latent_noise']!r}: give a number from 0 (the posterior "
                         f"means) to 1 (posterior samples)")
    try:
        cache = prepare_cache(cfg, ctx)
        own = task == "image" and check_encoder(cfg["model"]["encoder"]) == "conv"
        dino, dino_dir = prepare_dino(cfg, ctx) if task == "image" and not own else (None, None)
        meta = cache.meta
        torch.manual_seed(cfg["run"]["seed"])  # the initial weights (DDP broadcasts rank 0's anyway)
        sizes = {k: cfg["model"][k] for k in ("hidden_size", "depth", "num_heads", "patch_size", "mlp_ratio")}
        encoder = {"image_size": meta["image_size"], "widths": list(cfg["model"]["encoder_widths"])} if own else None
        net = build_generator(task, cfg["model"]["preset"], meta["latent_size"], meta["resolution"],
                              len(cache.labels), dino.hidden_size if dino is not None else 0, sizes,
                              cfg["data"]["condition"], encoder)
        if t_cfg["init_from"]:
            with torch.no_grad():
                widened = init_from(net, t_cfg["init_from"])
            if ctx.main:
                print(f"train_generator: started from {t_cfg['init_from']}"
                      + (f" (widened: {', '.join(widened)})" if widened else ""), file=sys.stderr)
        net = net.to(ctx.device).train()
        opt = torch.optim.AdamW(net.parameters(), lr=t_cfg["lr"], weight_decay=t_cfg["weight_decay"])
        ema = EMA(net, t_cfg["ema_decay"])
        start = 0
        found = latest_checkpoint(out) if resume else None
        if found is not None:
            _check_resume(found, task, cache)
            start = int(load_checkpoint(found, net, opt, ema, restore_rng=ctx.world == 1)["step"])
        info = {"task": task, "condition": cfg["data"]["condition"], "vae": meta["vae"]["folder"],
                "vae_sha256": meta["vae"]["sha256"], "dino": str(dino_dir.resolve()) if dino_dir else None,
                "encoder": "conv" if own else "dino",
                "dino_size": cfg["model"]["dino_size"], "image_size": meta["image_size"],
                "resolution": meta["resolution"], "latent_size": meta["latent_size"], "cache": meta["folder"],
                "frame": meta.get("frame", "garment")}
        extras = checkpoint_extras(info, cache.labels, meta["stats"]["shift"], meta["stats"]["scale"])
        vae_dir = _vae_folder(cfg["data"]["vae"] or meta["vae"]["folder"]) if ctx.main else None
        shift, scale = cache.stats(ctx.device)
        gen = Generator(task, ema.model, DiffGIVAE.from_pretrained(vae_dir).to(ctx.device).eval(), shift, scale,
                        LabelVocabulary(cache.labels), cfg["data"]["condition"], dino) if ctx.main else None
        conditions = Conditions(cfg, cache, net, dino, ctx.device)
    except BaseException:
        distributed.teardown()
        raise
    if ctx.main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
        where = (f"resumed at step {start} from {found}" if found is not None else
                 f"from the weights of {t_cfg['init_from']}" if t_cfg["init_from"] else "from scratch")
        print(f"train_generator: {task} ({type(net).__name__}), {len(cache)} cached latents of {meta['garments']} "
              f"garments, {ctx.world} process(es) on {ctx.device}, {where}", file=sys.stderr)
    model = distributed.wrap(net, ctx)
    stop = min(t_cfg["steps"], t_cfg["stop_at"]) if t_cfg["stop_at"] > 0 else t_cfg["steps"]
    sampler = StepBatchSampler(len(cache), t_cfg["batch_size"], start, stop, cfg["run"]["seed"], ctx.rank, ctx.world)
    mean, logvar = cache.tensors["mean"], cache.tensors["logvar"]
    board = Board(out / "tb", ctx.main)
    from tqdm import tqdm

    bar = tqdm(total=t_cfg["steps"], initial=start, desc=f"train_generator ({task})", unit="step",
               disable=not ctx.main)
    try:
        for step, rows in enumerate(sampler, start=start):
            t0 = time.perf_counter()
            g = step_generator(cfg["run"]["seed"], step, ctx.rank, ctx.device)
            idx = torch.tensor(rows)
            m, lv = mean[idx].to(ctx.device), logvar[idx].to(ctx.device)
            eps = torch.randn(m.shape, generator=g, device=ctx.device)  # drawn always: the same stream for any s
            z = m + float(t_cfg["latent_noise"]) * torch.exp(0.5 * lv) * eps
            x1 = (z - shift) / scale
            lr = learning_rate(cfg, step)
            for group in opt.param_groups:
                group["lr"] = lr
            loss = flow_loss(model, x1, conditions(idx, g), g, time_mean=t_cfg["time_mean"],
                             time_std=t_cfg["time_std"])
            if not bool(torch.isfinite(loss)):
                raise FloatingPointError(f"step {step}: the loss is {float(loss)}; lower train.lr")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            gnorm = torch.nn.utils.clip_grad_norm_(net.parameters(), t_cfg["grad_clip"])
            opt.step()
            ema.update(net)
            done = step + 1
            if done % log["every"] == 0 or done == t_cfg["steps"]:
                scalars = distributed.mean_over_ranks({"loss": float(loss.detach()), "lr": lr,
                                                       "grad_norm": float(gnorm),
                                                       "sec_per_step": time.perf_counter() - t0}, ctx)
                board.scalars(scalars, done, "train")
                bar.set_postfix(loss=f"{scalars['loss']:.4f}")
            if ctx.main and (done % log["image_every"] == 0 or done == t_cfg["steps"]):
                log_pictures(board, gen, cache, cfg, done)
            if ctx.main and (done % log["ckpt_every"] == 0 or done in (t_cfg["steps"], stop)):
                save_checkpoint(out, done, net, opt, ema, cfg, log["keep"], extras=extras)
            bar.update(1)
        distributed.barrier(ctx)
    finally:
        bar.close()
        board.close()
        distributed.teardown()
    return latest_checkpoint(out)


def resolve_config(config: Path | None, overrides: list[str], task: str | None) -> dict:
    """The resolved config, with ``--task`` folded into ``run.task`` (a config of another task is an error)."""
    cfg = load_config(DEFAULTS, config, overrides)
    if task is not None:
        check_task(task)
        if cfg["run"]["task"] and cfg["run"]["task"] != task:
            raise ValueError(f"--task {task}, but {config or 'the overrides'} set run.task = {cfg['run']['task']!r}")
        cfg["run"]["task"] = task
    if not cfg["run"]["task"]:
        raise ValueError("no task: give --task label, image or occupancy")
    check_task(cfg["run"]["task"])
    return cfg


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = training_parser("train_generator", __doc__.splitlines()[0], "gen_*.toml")
    parser.add_argument("--task", help="label, image or occupancy (default: the config's run.task)")
    args = parser.parse_args(argv)
    return run_training("train_generator", args, lambda: resolve_config(args.config, args.overrides, args.task),
                        train)


if __name__ == "__main__":
    sys.exit(main())

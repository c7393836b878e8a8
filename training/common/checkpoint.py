"""Resumable checkpoints without pickle: safetensors for every tensor, JSON for the rest.

    RUN/checkpoints/step-0001000/
        model/        config.json + model.safetensors (loads with the model's from_pretrained)
        ema/          the same for the EMA weights
        trainer.safetensors   optimiser tensors and the RNG states
        state.json    step, the resolved config, optimiser hyper-parameters, EMA update count
        ...           any extra text files the script passes (``extras``), e.g. a generator's latent stats

A checkpoint is written into a temporary folder and renamed into place, so a
crash mid-write leaves the previous checkpoints intact; only the newest
``keep`` are kept.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from diffgi.atomic import atomic_dir
from training.common.ema import EMA

PREFIX = "step-"
RESERVED = ("model", "ema", "trainer.safetensors", "state.json")


def _optimizer_split(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, state in sd["state"].items():
        for key, value in state.items():
            if torch.is_tensor(value):
                tensors[f"optimizer.{pid}.{key}"] = value.detach().cpu().contiguous()
            else:
                scalars[f"{pid}.{key}"] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _optimizer_join(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    state: dict[int, dict] = {}
    for name, value in tensors.items():
        if name.startswith("optimizer."):
            _, pid, key = name.split(".", 2)
            state.setdefault(int(pid), {})[key] = value
    for name, value in meta["scalars"].items():
        pid, key = name.split(".", 1)
        state.setdefault(int(pid), {})[key] = value
    # JSON turned tuples (Adam's betas) into lists; the optimisers expect tuples
    groups = [{k: (tuple(v) if isinstance(v, list) and k != "params" else v) for k, v in g.items()}
              for g in meta["param_groups"]]
    return {"state": state, "param_groups": groups}


def save_checkpoint(run: str | os.PathLike[str], step: int, model: nn.Module, optimizer: torch.optim.Optimizer,
                    ema: EMA | None, config: dict, keep: int = 3, extras: dict[str, str] | None = None) -> Path:
    """Write the checkpoint of ``step`` under ``run/checkpoints``; returns its folder.

    ``model`` (and ``ema.model``) must have ``save_pretrained(folder)``.
    ``extras`` maps file names to text written beside ``state.json`` in the
    same atomic rename (plain names only, none of the checkpoint's own).
    """
    for name in extras or {}:
        if not name or Path(name).name != name or name in RESERVED:
            raise ValueError(f"checkpoint extra {name!r}: give a plain file name other than {', '.join(RESERVED)}")
    root = Path(run) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"{PREFIX}{step:07d}"
    with atomic_dir(final) as tmp:
        model.save_pretrained(tmp / "model")
        if ema is not None:
            ema.model.save_pretrained(tmp / "ema")
        tensors, opt_meta = _optimizer_split(optimizer)
        tensors["rng.torch"] = torch.get_rng_state()
        if torch.cuda.is_available():
            for i, s in enumerate(torch.cuda.get_rng_state_all()):
                tensors[f"rng.cuda.{i}"] = s
        save_file(tensors, str(tmp / "trainer.safetensors"))
        state = {"step": step, "config": config, "optimizer": opt_meta,
                 "ema_updates": ema.updates if ema is not None else None}
        (tmp / "state.json").write_text(json.dumps(state, indent=1) + "\n")
        for name, text in (extras or {}).items():
            (tmp / name).write_text(text, encoding="utf-8")
    for stale in list_checkpoints(run)[:-keep] if keep > 0 else []:
        shutil.rmtree(stale)
    return final


def list_checkpoints(run: str | os.PathLike[str]) -> list[Path]:
    """The complete checkpoints of a run, oldest first."""
    root = Path(run) / "checkpoints"
    if not root.is_dir():
        return []
    return sorted(p for p in root.glob(f"{PREFIX}*") if (p / "state.json").is_file())


def latest_checkpoint(run: str | os.PathLike[str]) -> Path | None:
    """The newest complete checkpoint of a run, or ``None``."""
    found = list_checkpoints(run)
    return found[-1] if found else None


def _load_weights(module: nn.Module, folder: Path) -> None:
    cfg_path, weights = folder / "config.json", folder / "model.safetensors"
    for path in (cfg_path, weights):
        if not path.is_file():
            raise FileNotFoundError(f"{folder}: no {path.name}; the checkpoint is incomplete")
    saved = json.loads(cfg_path.read_text())
    if saved.get("model") != type(module).__name__:
        raise ValueError(f"{folder}: holds a {saved.get('model')!r}, not a {type(module).__name__}")
    try:
        module.load_state_dict(load_file(str(weights)), strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{folder}: the weights do not fit this model ({saved}): {exc}") from exc


def load_checkpoint(folder: str | os.PathLike[str], model: nn.Module, optimizer: torch.optim.Optimizer | None = None,
                    ema: EMA | None = None, restore_rng: bool = True) -> dict:
    """Load a checkpoint into live objects; returns its ``state.json`` (``step``, ``config``, ...).

    Raises:
        FileNotFoundError: a missing checkpoint or part of it.
        ValueError: weights of another model or layout.
    """
    folder = Path(folder)
    if not (folder / "state.json").is_file():
        raise FileNotFoundError(f"{folder}: no state.json; not a training checkpoint")
    state = json.loads((folder / "state.json").read_text())
    _load_weights(model, folder / "model")
    if ema is not None:
        _load_weights(ema.model, folder / "ema")
        ema.updates = int(state.get("ema_updates") or 0)
    tensors = load_file(str(folder / "trainer.safetensors"))
    if optimizer is not None:
        optimizer.load_state_dict(_optimizer_join(tensors, state["optimizer"]))
    if restore_rng:
        torch.set_rng_state(tensors["rng.torch"])
        cuda = [tensors[k] for k in sorted(tensors) if k.startswith("rng.cuda.")]
        if cuda and torch.cuda.is_available() and len(cuda) == torch.cuda.device_count():
            torch.cuda.set_rng_state_all(cuda)
    return state


def model_folder(path: str | os.PathLike[str], prefer_ema: bool = True) -> Path:
    """The model folder a path names: a model folder itself, a checkpoint (its ``ema/`` or ``model/``) or a run.

    Raises:
        FileNotFoundError: nothing loadable there.
    """
    path = Path(path)
    if (path / "config.json").is_file() and (path / "model.safetensors").is_file():
        return path
    if (path / "checkpoints").is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise FileNotFoundError(f"{path}: the run has no complete checkpoint yet")
        path = found
    for name in (("ema", "model") if prefer_ema else ("model",)):
        if (path / name / "config.json").is_file():
            return path / name
    raise FileNotFoundError(f"{path}: neither a model folder (config.json) nor a checkpoint or run folder")


def trained_data(folder: str | os.PathLike[str], key: str) -> str | None:
    """A ``data`` setting (``boundary``, ``frame``) a model folder was trained with, from its checkpoint or run."""
    folder = Path(folder)
    for candidate in (folder.parent / "state.json", folder.parent.parent.parent / "config.json",
                      folder / "training.json"):
        if candidate.is_file():
            cfg = json.loads(candidate.read_text())
            cfg = cfg.get("config", cfg)
            if isinstance(cfg.get("data"), dict) and key in cfg["data"]:
                return cfg["data"][key]
    return None


def begin_run(cfg: dict, net: nn.Module, resume: bool) -> tuple[torch.optim.Optimizer, EMA, int, int, bool]:
    """The AdamW optimiser and EMA of a small trainer's ``net`` (``train.lr``, ``train.weight_decay``,
    ``train.ema_decay``), restored from ``run.out``'s latest checkpoint when ``resume``; the run folder made and its
    ``config.json`` written. Returns ``(optimiser, ema, first step, step to stop before, resumed)``, the stop being
    ``train.stop_at`` where set below ``train.steps``."""
    out, t = Path(cfg["run"]["out"]), cfg["train"]
    opt = torch.optim.AdamW(net.parameters(), lr=t["lr"], weight_decay=t["weight_decay"])
    ema = EMA(net, t["ema_decay"])
    found = latest_checkpoint(out) if resume else None
    start = int(load_checkpoint(found, net, opt, ema)["step"]) if found is not None else 0
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    stop = min(t["steps"], t["stop_at"]) if t["stop_at"] > 0 else t["steps"]
    return opt, ema, start, stop, found is not None

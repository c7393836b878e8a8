"""Model folders: ``config.json`` (constructor arguments + ``"model"``) and ``model.safetensors``.

A network that mixes in :class:`SerialMixin` records its constructor
arguments with :meth:`SerialMixin.register_config` and gains
``save_pretrained(folder)`` and ``from_pretrained(folder, expect=None)``.
Weights are only ever read with safetensors, never unpickled.
"""

from __future__ import annotations

import inspect
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import torch

CONFIG, WEIGHTS = "config.json", "model.safetensors"
T = TypeVar("T", bound="SerialMixin")


def _jsonable(value: Any, what: str) -> Any:
    """``value`` after a JSON round trip (tuples become lists), or a ValueError."""
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} is not JSON-serialisable ({exc})") from exc


def read_config(folder: str | os.PathLike[str], model: str) -> dict[str, Any]:
    """The constructor arguments stored in ``folder/config.json`` for a ``model``.

    Args:
        folder: the model folder.
        model: the class name the config must name.

    Raises:
        FileNotFoundError: no folder or no ``config.json``.
        ValueError: unreadable JSON, or a config of another model.
    """
    path = Path(folder) / CONFIG
    if not path.is_file():
        raise FileNotFoundError(f"{folder}: no {CONFIG}; not a {model} folder")
    try:
        cfg = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: not a readable JSON config ({exc})") from exc
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(cfg).__name__}")
    if cfg.get("model") != model:
        raise ValueError(f"{folder}: holds a {cfg.get('model')!r}, not a {model}")
    return {k: v for k, v in cfg.items() if k != "model"}


class SerialMixin:
    """Save and load an ``nn.Module`` as ``config.json`` + ``model.safetensors``.

    The subclass calls ``self.register_config(**kwargs)`` in ``__init__`` with
    every constructor argument; ``cls(**config)`` must rebuild the same
    architecture. Non-persistent buffers (fixed positional tables) are not saved.
    """

    config: dict[str, Any]

    def register_config(self, **kwargs: Any) -> None:
        """Record the constructor arguments (JSON-serialisable) as ``self.config``.

        Raises:
            TypeError: a name that is not a constructor parameter, or ``"model"``
                (a programming error of the subclass, not of the user).
            ValueError: a value that JSON cannot hold.
        """
        params = set(inspect.signature(type(self).__init__).parameters) - {"self"}
        unknown = sorted(set(kwargs) - params) + (["model"] if "model" in kwargs else [])
        if unknown:
            raise TypeError(f"{type(self).__name__}: config names {unknown} are not constructor parameters")
        self.config = _jsonable(dict(kwargs), f"{type(self).__name__} config")

    def save_pretrained(self, folder: str | os.PathLike[str], dtype: torch.dtype | None = None) -> None:
        """Write ``folder/model.safetensors`` then ``folder/config.json``, each atomically.

        The folder (and its parents) are created if needed. ``dtype`` stores the floating-point tensors in that type
        (e.g. ``torch.float16``: half the file of float32 weights); :meth:`from_pretrained` casts them back to the
        model's own.
        """
        from safetensors.torch import save_file

        from diffgi.atomic import atomic_path, write_text_atomic

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().contiguous().cpu() for k, v in self.state_dict().items()}  # type: ignore[attr-defined]
        if dtype is not None:
            state = {k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()}
        with atomic_path(folder / WEIGHTS) as tmp:
            save_file(state, str(tmp))
        text = json.dumps({"model": type(self).__name__, **self.config}, indent=1) + "\n"
        write_text_atomic(folder / CONFIG, text)

    @classmethod
    def from_pretrained(cls: type[T], folder: str | os.PathLike[str], expect: Mapping[str, Any] | None = None) -> T:
        """Load a folder written by :meth:`save_pretrained` (on the CPU, in training mode).

        Args:
            folder: the model folder.
            expect: config entries the caller requires, e.g. ``{"hidden_size": 768}``.

        Raises:
            FileNotFoundError: missing folder, ``config.json`` or ``model.safetensors``.
            ValueError: another model class, a config that differs from ``expect``
                or that the constructor rejects, or weights that do not fit.
        """
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        name = cls.__name__
        cfg = read_config(folder, name)
        for key, want in _jsonable(dict(expect or {}), "expect").items():
            if cfg.get(key) != want:
                raise ValueError(f"{folder}: a {name} with {key}={cfg.get(key)!r}, but {key}={want!r} was asked for")
        weights = Path(folder) / WEIGHTS
        if not weights.is_file():
            raise FileNotFoundError(f"{folder}: no {WEIGHTS}; the {name} folder is incomplete")
        _check_sizes(cfg, f"{folder}/{CONFIG}")
        shapes = _weight_shapes(weights)
        # the architecture first on the meta device (nothing allocated): a config that does not match the weights
        # (e.g. 65536 channels) is refused before any memory is spent on it
        try:
            with torch.device("meta"):
                probe = cls(**cfg)
        except Exception as exc:  # noqa: BLE001 - any failure to build from the file's config is a bad folder
            raise ValueError(f"{folder}: the config does not describe a {name} ({type(exc).__name__}: {exc})") \
                from exc
        wanted = {k: tuple(v.shape) for k, v in probe.state_dict().items()}  # type: ignore[attr-defined]
        if wanted != shapes:
            differ = sorted(set(wanted) ^ set(shapes)) or [k for k in wanted if wanted[k] != shapes[k]]
            raise ValueError(f"{folder}: the weights do not fit this {name} config ({len(differ)} tensors differ, "
                             f"e.g. {differ[0]})")
        try:
            model = cls(**cfg)
        except Exception as exc:  # noqa: BLE001
            raise ValueError(f"{folder}: the config does not describe a {name} ({type(exc).__name__}: {exc})") \
                from exc
        try:
            state = load_file(str(weights))
        except (SafetensorError, OSError) as exc:
            raise ValueError(f"{weights}: not a readable safetensors file ({exc})") from exc
        try:
            model.load_state_dict(state, strict=True)  # type: ignore[attr-defined]
        except RuntimeError as exc:
            raise ValueError(f"{folder}: the weights do not fit this {name} config ({exc})") from exc
        return model


MAX_CONFIG_INT = 65536  # channels, sizes, widths
MAX_CONFIG_COUNT = 256  # layers, blocks, heads, depth: building even an empty model takes time per layer
_COUNTS = {"layers_per_block", "depth", "num_heads", "num_layers", "layers", "heads", "num_blocks", "n_layers"}


def _check_sizes(cfg: Mapping[str, Any], where: str) -> None:
    """Refuse a config whose numbers would take a model of absurd size to build (before building anything)."""
    def walk(key: str, v: Any) -> None:
        if isinstance(v, bool):
            return
        if isinstance(v, (int, float)):
            cap = MAX_CONFIG_COUNT if key in _COUNTS else MAX_CONFIG_INT
            if not (-cap <= v <= cap):
                raise ValueError(f"{where}: {key} = {str(v)[:30]} is out of range (at most {cap})")
        elif isinstance(v, list):
            if len(v) > MAX_CONFIG_COUNT:
                raise ValueError(f"{where}: {key} lists {len(v)} entries (at most {MAX_CONFIG_COUNT})")
            for x in v:
                walk(key, x)
        elif isinstance(v, dict):
            for k, x in v.items():
                walk(str(k), x)

    for k, v in cfg.items():
        walk(str(k), v)


def _weight_shapes(path: Path) -> dict[str, tuple[int, ...]]:
    """The tensor shapes a safetensors file holds, from its header alone."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            return {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise ValueError(f"{path}: not a readable safetensors file ({exc})") from exc


def count_parameters(module: torch.nn.Module) -> int:
    """The number of parameters of ``module`` (works on the ``meta`` device too)."""
    return sum(p.numel() for p in module.parameters())

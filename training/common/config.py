"""Training configs: a TOML file over the script's defaults, then ``section.key=value`` overrides.

    cfg = load_config(DEFAULTS, "training/configs/vae_small.toml", ["train.steps=2", "data.root='data/x'"])

Every key must already exist in the defaults (a typo is an error, not a
silently ignored setting); override values are parsed as TOML values, so
``2``, ``1e-4``, ``true`` and ``"text"`` mean what they look like, and a bare
word is taken as a string. The resolved config is what checkpoints store.
"""

from __future__ import annotations

import copy
import os
import tomllib
from pathlib import Path


def _merge(base: dict, update: dict, where: str) -> None:
    for key, value in update.items():
        name = f"{where}{key}"
        if key not in base:
            raise ValueError(f"unknown config key {name!r}; known: {', '.join(where + k for k in base)}")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ValueError(f"config key {name!r} is a section; give {name}.<key>=...")
            _merge(base[key], value, name + ".")
        else:
            if isinstance(value, dict):
                raise ValueError(f"config key {name!r} is a value, not a section")
            if isinstance(base[key], float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if base[key] is not None and type(value) is not type(base[key]):
                raise ValueError(f"config key {name!r} takes a {type(base[key]).__name__}, got {value!r}")
            base[key] = value


def parse_override(text: str) -> dict:
    """``"a.b=3"`` -> ``{"a": {"b": 3}}`` (the value read as TOML, else as a plain string)."""
    if "=" not in text:
        raise ValueError(f"override {text!r}: write section.key=value")
    path, raw = text.split("=", 1)
    keys = [k.strip() for k in path.split(".")]
    if not all(keys):
        raise ValueError(f"override {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    out: dict = {keys[-1]: value}
    for key in reversed(keys[:-1]):
        out = {key: out}
    return out


def load_config(defaults: dict, path: str | os.PathLike[str] | None = None, overrides: list[str] = ()) -> dict:
    """The resolved config: ``defaults``, then the TOML file at ``path``, then the overrides.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: unreadable TOML, an unknown key or a value of the wrong type.
    """
    cfg = copy.deepcopy(defaults)
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such config file")
        try:
            _merge(cfg, tomllib.loads(path.read_text()), "")
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from exc
    for text in overrides:
        _merge(cfg, parse_override(text), "")
    return cfg

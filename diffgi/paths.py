"""Where the shipped files are: ``resources/`` (default weights, mannequin, example patterns, icons).

In a source checkout (or an editable install) that is the repository's
``resources/`` folder. A wheel installs the same tree as data files under
``<prefix>/share/diffgi/resources``. ``$DIFFGI_RESOURCES`` overrides both
(a desktop bundle sets it).
"""

from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path


def resources_dir() -> Path:
    """The ``resources`` folder in use (see the module docstring); it may not exist in a broken install."""
    env = os.environ.get("DIFFGI_RESOURCES")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[1] / "resources"
    if checkout.is_dir():
        return checkout
    for prefix in (sysconfig.get_paths()["data"], sys.prefix, sys.base_prefix):
        installed = Path(prefix) / "share" / "diffgi" / "resources"
        if installed.is_dir():
            return installed
    return checkout


def example_pattern(family: str = "tee") -> Path:
    """The shipped native pattern of a template family."""
    return resources_dir() / "examples" / "patterns" / f"{family}.json"


def default_weights() -> Path:
    """The folder of the shipped weights (``resources/weights``)."""
    return resources_dir() / "weights"


def cache_root() -> Path:
    """Where what is expensive to remake and cheap to keep is cached (exported networks, deformed bodies, the
    collider's body samples): ``$DIFFGI_CACHE``, else ``~/.cache/diffgi``. Not created here."""
    root = os.environ.get("DIFFGI_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "diffgi"


def read_cached(path: Path, names: tuple[str, ...]) -> dict | None:
    """The arrays ``names`` of a cache file :func:`keep_cached` wrote (no pickles), or ``None`` when the file is
    missing, unreadable or lacks one of them."""
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as d:
            return {n: d[n].copy() for n in names}
    except (OSError, KeyError, ValueError):
        return None


def keep_cached(path: Path, **arrays) -> None:
    """Write ``arrays`` to the cache file ``path`` (``.npz``) atomically for a later process; a cache that cannot be
    written is skipped."""
    import numpy as np

    from diffgi.atomic import atomic_path

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, **arrays)
    except OSError:
        pass

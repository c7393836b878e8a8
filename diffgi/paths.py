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
    """Where what is expensive to remake and cheap to keep is cached (exported networks, deformed bodies):
    ``$DIFFGI_CACHE``, else ``~/.cache/diffgi``. Not created here."""
    root = os.environ.get("DIFFGI_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "diffgi"

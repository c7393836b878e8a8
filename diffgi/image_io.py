"""Atomic image writes through OpenImageIO (EXR, PNG, ...; the format follows the suffix)."""

from __future__ import annotations

import os

import numpy as np

from diffgi.atomic import atomic_path


def write_image(path: str | os.PathLike[str], pixels_hwc: np.ndarray, spec) -> None:
    """Write ``(H, W, C)`` pixels with an ``OpenImageIO.ImageSpec`` to ``path``, atomically.

    Raises:
        OSError: OpenImageIO cannot create or write the file (its message included).
    """
    import OpenImageIO as oiio

    kind = os.path.splitext(str(path))[1].lstrip(".").upper() or "image"
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot write {kind} ({oiio.geterror()})")
        ok = out.write_image(np.ascontiguousarray(pixels_hwc))
        out.close()
        if not ok:
            raise OSError(f"{path}: cannot write {kind} ({oiio.geterror()})")

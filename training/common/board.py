"""TensorBoard logging on the main rank: scalars and pictures of geometry images and normal maps."""

from __future__ import annotations

import os

import numpy as np
import torch

from diffgi.render import render_normals, to_rgb


def gi_picture(x_4rr: torch.Tensor) -> np.ndarray:
    """``(R, 2R, 3)`` uint8: the positions as colours beside the boundary channel (red inside, blue outside)."""
    x = x_4rr.detach().float().cpu()
    pos = ((x[:3].permute(1, 2, 0) + 1) * 127.5).clamp(0, 255).to(torch.uint8).numpy()
    b = x[3].clamp(-1, 1).numpy()
    bnd = np.zeros(b.shape + (3,), dtype=np.uint8)
    bnd[..., 0] = (np.clip(b, 0, 1) * 255).astype(np.uint8)
    bnd[..., 2] = (np.clip(-b, 0, 1) * 255).astype(np.uint8)
    bnd[np.abs(b) < 0.02] = 255  # the zero level in white
    return np.concatenate([pos, bnd], axis=1)


def normals_picture(mesh, size: int = 128) -> np.ndarray:
    """``(size, 4 size, 3)`` uint8: the four views of a mesh's normals (black when it is empty)."""
    if mesh is None or len(mesh.faces_f3) == 0:
        return np.zeros((size, 4 * size, 3), dtype=np.uint8)
    with torch.no_grad():
        maps = render_normals(mesh.verts_v3.detach().float(), mesh.faces_f3, size)
    return np.concatenate(list(to_rgb(maps)), axis=1)


class Board:
    """A ``SummaryWriter`` on the main rank, nothing on the others (or without TensorBoard installed)."""

    def __init__(self, folder: str | os.PathLike[str], enabled: bool) -> None:
        self.writer = None
        if enabled:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError as exc:  # pragma: no cover - the training extra brings it
                raise ImportError("TensorBoard logging needs the training extra: pip install -e '.[training]'") \
                    from exc
            self.writer = SummaryWriter(str(folder))

    def scalars(self, values: dict[str, float], step: int, prefix: str) -> None:
        """Log ``prefix/name`` for every value."""
        if self.writer is not None:
            for k, v in values.items():
                self.writer.add_scalar(f"{prefix}/{k}", v, step)

    def image(self, tag: str, picture_hw3: np.ndarray, step: int) -> None:
        """Log one uint8 ``(H, W, 3)`` picture."""
        if self.writer is not None:
            self.writer.add_image(tag, picture_hw3, step, dataformats="HWC")

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()

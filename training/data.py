"""Geometry-image datasets made by ``training/make_dataset.py``: a manifest and one ``gi.exr`` per garment.

Each item is the network input ``(4, R, R)`` (positions normalised by the
garment's own centre and scale, the boundary channel as ``tsdf / truncation``
or, for the occupancy ablation, as ``+-1``) and the TSDF reference of the
same garment, from which evaluation extracts the ground-truth mesh.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from torch.utils.data import Dataset

from diffgi.geometry_image import GeometryImage
from diffgi.models.gi_tensor import FRAMES, to_tensor

BOUNDARIES = ("tsdf", "occupancy")
SPLITS = ("train", "val", "test", "all", "held_out")


def garment_folder(root: Path, entry: dict) -> Path:
    """The folder of one manifest entry (synthetic ``gNNNNNN`` or a converted mesh's relative path)."""
    if "source" in entry:
        return root / "garments" / entry["source"]
    return root / "garments" / f"g{entry['index']:06d}"


def read_split(root: str | os.PathLike[str], split: str, held_out: tuple[str, ...] = ()) -> list[Path]:
    """The ``gi.exr`` files of the garments of ``split`` (``train``, ``val``, ``test``, ``all`` or ``held_out``).

    ``held_out`` names tags (the manifest's per-garment ``tags``: a family such as ``jumpsuit``, a part such as
    ``hood`` or ``godet``): garments carrying any of them leave train, val and test and make the ``held_out``
    split, the variant that measures how a model does on what it never saw.

    Raises:
        FileNotFoundError: no ``manifest.json`` under ``root``.
        ValueError: an unknown split.
    """
    root = Path(root)
    manifest = root / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"{root}: no manifest.json; make the dataset with training/make_dataset.py")
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose {', '.join(SPLITS)}")
    if split == "held_out" and not held_out:
        raise ValueError("the held_out split needs the tags to hold out (e.g. hood, godet, jumpsuit)")
    entries = [e for e in json.loads(manifest.read_text())["garments"] if e.get("status") == "done"]
    return [garment_folder(root, e) / "gi.exr" for e in entries if in_split(e, split, held_out)]


def in_split(entry: dict, split: str, held_out: tuple[str, ...] = ()) -> bool:
    """Whether a finished manifest entry belongs to ``split`` (see :func:`read_split`) with ``held_out`` tags out.

    The tags come from the recorded design where there is one, so garments made before a tag existed carry it too.
    """
    if held_out:
        from training.make_dataset import design_tags

        d = entry.get("design")
        tags = design_tags(entry.get("family", ""), d) if isinstance(d, dict) else entry.get("tags", ())
        if set(held_out) & set(tags):
            return split == "held_out"
    return split != "held_out" and (split == "all" or entry.get("split") == split)


def split_tags(text: str) -> tuple[str, ...]:
    """``"outfit, hood"`` -> ``("outfit", "hood")``: a command line's comma-separated held-out tags."""
    return tuple(t.strip() for t in text.split(",") if t.strip())


def boundary_channel(x: torch.Tensor, boundary: str) -> torch.Tensor:
    """``x`` ``(..., 4, R, R)`` with its TSDF channel kept or replaced by the occupancy ``+-1``."""
    if boundary not in BOUNDARIES:
        raise ValueError(f"unknown boundary {boundary!r}; choose {' or '.join(BOUNDARIES)}")
    if boundary == "tsdf":
        return x
    out = x.clone()
    out[..., 3, :, :] = torch.where(x[..., 3, :, :] > 0, 1.0, -1.0)
    return out


class GIDataset(Dataset):
    """The geometry images of one split, as ``(input_4rr, reference_4rr)`` pairs.

    An item is asked for by index, or by ``(index, k)`` for the image rotated
    by ``k`` quarter turns in its plane (the charts keep their shapes and the
    garment is the same; :class:`~training.common.batches.StepBatchSampler`
    draws ``k`` with ``rot90=True``).

    Args:
        root: the dataset folder (holding ``manifest.json``).
        split: ``train``, ``val``, ``test``, ``all`` or ``held_out`` (see :func:`read_split`).
        boundary: ``tsdf`` (DiffGI) or ``occupancy`` (the binary-mask ablation).
        frame: positions in each ``garment``'s own box, or in the fixed ``body``
            frame (synthetic drapes on the standard mannequin; what the drape
            generators need).
        limit: use at most this many garments (0: all).
        cache: keep decoded images in memory after the first read.
        with_keys: items are ``(input, reference, key)`` with ``key`` the
            ``(index, k)`` pair as a tensor (for caches of per-item results).
        held_out: tags whose garments leave the other splits for ``held_out``.
    """

    def __init__(self, root: str | os.PathLike[str], split: str, boundary: str = "tsdf", limit: int = 0,
                 cache: bool = True, frame: str = "garment", with_keys: bool = False,
                 held_out: tuple[str, ...] = ()) -> None:
        if boundary not in BOUNDARIES:
            raise ValueError(f"unknown boundary {boundary!r}; choose {' or '.join(BOUNDARIES)}")
        if frame not in FRAMES:
            raise ValueError(f"unknown position frame {frame!r}; choose {' or '.join(FRAMES)}")
        self.frame, self.with_keys = frame, with_keys
        self.files = read_split(root, split, held_out)
        if limit > 0:
            self.files = self.files[:limit]
        self.boundary, self.cache = boundary, cache
        self._cache: dict[int, torch.Tensor] = {}
        self.resolution = GeometryImage.load(self.files[0]).resolution if self.files else 0

    def __len__(self) -> int:
        return len(self.files)

    def reference(self, i: int) -> torch.Tensor:
        """``(4, R, R)`` the TSDF tensor of garment ``i``, unrotated."""
        if i in self._cache:
            return self._cache[i]
        gi = GeometryImage.load(self.files[i])
        if gi.resolution != self.resolution:
            raise ValueError(f"{self.files[i]}: {gi.resolution}^2, but the split is {self.resolution}^2")
        x = to_tensor(gi, self.frame)
        if self.cache:
            self._cache[i] = x
        return x

    def __getitem__(self, key: int | tuple[int, int]) -> tuple[torch.Tensor, ...]:
        i, k = key if isinstance(key, tuple) else (key, 0)
        ref = self.reference(i)
        if k % 4:
            ref = torch.rot90(ref, k, dims=(1, 2))
        if self.with_keys:
            return boundary_channel(ref, self.boundary), ref, torch.tensor([i, k % 4])
        return boundary_channel(ref, self.boundary), ref

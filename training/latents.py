"""The latent cache the generators train on: one DiffGI-VAE pass over a split, with every condition.

    python -m training.latents --data data/synthetic --vae runs/vae_small --out data/latents/train --variants 4

``OUT/latents.safetensors`` holds, per row (a garment in one layout):

    mean, logvar  (N, 4, h, w)  float32  the VAE posterior (h = R / 8)
    label         (N,)          int64    family index into the vocabulary
    cond          (N, 1, R, R)  float16  the garment's own TSDF / truncation in that layout (the
                                         pattern's exact TSDF for make_dataset garments): the
                                         occupancy generator's condition
    placement     (N, 3, R, R)  float16  where each pixel's pattern point starts the drape, in the
                                         VAE's position frame (0 outside the panels and for garments
                                         without pattern.json): the ``tsdf+placement`` condition
    image         (N, 3, S, S)  uint8    front-view normal map of the DMS mesh (the image condition)
    garment       (N,)          int64    position of the garment in ``manifest.json``'s list
    variant       (N,)          int64    0 = the stored ``gi.exr``, k > 0 = re-laid-out copy k

and ``OUT/cache.json`` the VAE (folder, config, weights digest), the label
vocabulary (sorted family names of the whole manifest), the build settings
and the latent statistics: per-channel ``shift`` and ``scale``, the mean and
standard deviation of the posterior means over the cache; generators model
``(z - shift) / scale``. Variants ``1..K-1`` of a garment with ``drape.obj``
and ``pattern.json`` are the same drape re-laid out by
:func:`~diffgi.garment.drape_gi.drape_to_gi` with seeded random quarter turns
per panel; garments without those files keep their stored layout only.
With ``layout = "family"`` every garment is re-laid out from its drape with every
panel of its family in one fixed slot (:mod:`diffgi.garment.family_layout`; the
slots, built from all the manifest's garments, are kept in
``OUT/family_layouts.json``): what a generator from a family name alone learns
best from.
Both files are written atomically, ``cache.json`` last (its presence marks
a complete cache).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from diffgi.atomic import atomic_path, write_text_atomic
from diffgi.geometry_image import GeometryImage
from diffgi.models.gi_tensor import to_tensor
from training.data import garment_folder, in_split, split_tags

TENSORS, META = "latents.safetensors", "cache.json"
DEFAULT_FAMILY = "garment"  # the class of manifest entries without a "family" (converted meshes)
BUILD_KEYS = ("split", "variants", "seed", "limit", "image_size", "held_out", "layout")
FAMILY_LAYOUTS = "family_layouts.json"  # the slots of a cache built with layout = "family"
LAYOUTS = ("stored", "family")


def vocabulary(entries: list[dict]) -> list[str]:
    """The sorted family names of the finished garments of a manifest (all splits, so every cache agrees)."""
    return sorted({e.get("family", DEFAULT_FAMILY) for e in entries if e.get("status") == "done"})


def file_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file (identifies the VAE weights a cache was encoded with)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def latent_stats(mean_n4hw: torch.Tensor) -> tuple[list[float], list[float]]:
    """Per-channel mean and standard deviation of posterior means ``(N, C, h, w)`` (float64, as lists)."""
    m = mean_n4hw.double().transpose(0, 1).reshape(mean_n4hw.shape[1], -1)  # (C, N h w)
    std = m.std(dim=1, unbiased=False)
    return m.mean(dim=1).tolist(), torch.where(std > 1e-8, std, torch.ones_like(std)).tolist()


def front_normals(x_4rr: torch.Tensor, size: int) -> torch.Tensor:
    """``(3, size, size)`` uint8 front-view normal map (``(n + 1) / 2`` colours) of the DMS mesh of ``x``."""
    from diffgi.dms import extract
    from diffgi.render import render_normals, to_rgb

    mesh = extract(x_4rr[3].float(), x_4rr[:3].float())
    if len(mesh.faces_f3) == 0:
        return torch.zeros(3, size, size, dtype=torch.uint8)
    with torch.no_grad():
        maps = render_normals(mesh.verts_v3.detach(), mesh.faces_f3, size, views=("front",))  # (1, S, S, 3)
    return torch.from_numpy(to_rgb(maps)[0]).permute(2, 0, 1).contiguous()  # (3, S, S)


def family_slots(root: Path, entries: list[dict], resolution: int, base_resolution: int,
                 progress: bool = True) -> dict:
    """Per family, the panel slots of all the finished garments of a manifest (every split, so every cache of one
    dataset agrees) from their drapes (:func:`diffgi.garment.family_layout.build_slots`), on the canvas of their
    geometry images (``base_resolution`` pixels, slots four working pixels apart as a garment's own packing has
    them).

    Raises:
        FileNotFoundError: a finished garment without ``drape.obj``.
    """
    from tqdm import tqdm

    from diffgi.garment.family_layout import build_slots, panel_boxes
    from diffgi.obj_io import read_obj

    boxes: dict[str, list] = {}
    done = [e for e in entries if e.get("status") == "done"]
    for entry in tqdm(done, desc="family layouts", unit="garment", disable=not progress):
        path = garment_folder(root, entry) / "drape.obj"
        if not path.is_file():
            raise FileNotFoundError(f"{path.parent}: no drape.obj to lay out again; build with layout = 'stored'")
        boxes.setdefault(entry.get("family", DEFAULT_FAMILY), []).append(panel_boxes(read_obj(path)))
    padding = 4.0 * base_resolution / resolution
    return {k: build_slots(k, v, base_resolution, padding) for k, v in sorted(boxes.items())}


def _family_gi(folder: Path, gi: GeometryImage, slots) -> GeometryImage:
    """The garment's geometry image with its panels in their family's slots."""
    from diffgi.garment.drape_gi import drape_to_gi
    from diffgi.garment.io.native import load_pattern
    from diffgi.obj_io import read_obj

    if not (folder / "pattern.json").is_file():
        raise FileNotFoundError(f"{folder}: no pattern.json to lay out again; build with layout = 'stored'")
    mesh = read_obj(folder / "drape.obj")
    return drape_to_gi(mesh, load_pattern(folder / "pattern.json"), gi.resolution, gi.meta.base_resolution,
                       layout=slots.mesh_layout(mesh))


def _relayouts(folder: Path, gi: GeometryImage, count: int, rng: np.random.Generator) -> list[GeometryImage]:
    """``count`` re-laid-out geometry images of one drape, each with random quarter turns per panel."""
    from diffgi.garment.drape_gi import drape_to_gi
    from diffgi.garment.io.native import load_pattern
    from diffgi.obj_io import read_obj

    mesh, pattern = read_obj(folder / "drape.obj"), load_pattern(folder / "pattern.json")
    out = []
    for _ in range(count):
        turns = rng.integers(0, 4, len(pattern.panels))
        if not turns.any():  # the stored layout already is variant 0
            turns[rng.integers(len(turns))] = rng.integers(1, 4)
        out.append(drape_to_gi(mesh, pattern, gi.resolution, gi.meta.base_resolution, rotations=turns))
    return out


def placement_of(gi: GeometryImage, pattern, frame: str, folder: Path) -> torch.Tensor:
    """``(3, R, R)`` the placement map of a garment's pattern in the chart layout of ``gi``, in ``frame``
    (zeros without a pattern).

    Raises:
        ValueError: a geometry image whose charts are not the pattern's panels.
    """
    from diffgi.garment.layout import placement_map
    from diffgi.models.gi_tensor import frame_of

    r = gi.resolution
    if pattern is None:
        return torch.zeros(3, r, r)
    layout = gi.meta.layout
    if [c.name for c in layout.charts] != pattern.panel_names:
        raise ValueError(f"{folder}: the geometry image's charts are not the panels of its pattern.json; "
                         f"remake the garment with training/make_dataset.py")
    center, scale = frame_of(gi, frame)
    p = (placement_map(pattern, layout, gi.chart) - np.asarray(center, dtype=np.float32)[:, None, None]) / scale
    return torch.from_numpy(np.where(gi.chart >= 0, p, 0).astype(np.float32))


def build_cache(data_root: str | os.PathLike[str], vae_folder: str | os.PathLike[str], out: str | os.PathLike[str],
                split: str = "train", variants: int = 1, seed: int = 0, limit: int = 0, image_size: int = 224,
                batch: int = 8, device: str = "cpu", progress: bool = True, held_out: tuple[str, ...] = (),
                layout: str = "stored") -> Path:
    """Encode a split into a latent cache folder (see the module docstring); returns the folder.

    Args:
        data_root: the dataset folder (``manifest.json``).
        vae_folder: a DiffGI-VAE model folder, checkpoint or run (its EMA weights).
        out: the cache folder (created; an existing cache there is replaced).
        split: ``train``, ``val``, ``test`` or ``all``.
        variants: layouts per garment ``K`` (1: the stored one only).
        seed: seed of the panel turns of the re-laid-out variants.
        limit: at most this many garments (0: all).
        image_size: side ``S`` of the front normal maps.
        batch: garments per VAE call.
        held_out: tags whose garments are left out (:func:`~training.data.read_split`'s ``held_out``).
        layout: ``"stored"`` (each garment's own ``gi.exr``) or ``"family"`` (its panels in its family's slots).

    Raises:
        FileNotFoundError: no manifest, VAE or ``gi.exr``.
        ValueError: bad settings, an empty split, or geometry images of mixed resolutions.
    """
    from safetensors.torch import save_file
    from tqdm import tqdm

    from diffgi.garment.io.native import load_pattern
    from diffgi.models.vae import DiffGIVAE
    from training.common.checkpoint import model_folder, trained_data

    root, out = Path(data_root), Path(out)
    if variants < 1:
        raise ValueError(f"variants must be at least 1, got {variants}")
    if image_size < 8:
        raise ValueError(f"image_size must be at least 8 pixels, got {image_size}")
    if split not in ("train", "val", "test", "all"):
        raise ValueError(f"unknown split {split!r}; choose train, val, test or all")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose stored or family")
    if layout == "family" and variants > 1:
        raise ValueError("layout 'family' keeps every panel in its slot; it takes variants = 1")
    manifest = root / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"{root}: no manifest.json; make the dataset with training/make_dataset.py")
    entries = json.loads(manifest.read_text())["garments"]
    labels = vocabulary(entries)
    held_out = tuple(held_out)
    chosen = [(pos, e) for pos, e in enumerate(entries) if e.get("status") == "done" and in_split(e, split, held_out)]
    chosen = chosen[:limit] if limit > 0 else chosen
    if not chosen:
        raise ValueError(f"{root}: the {split!r} split has no finished garments")
    slots = None
    if layout == "family":
        first = garment_folder(root, chosen[0][1]) / "gi.exr"
        if not first.is_file():
            raise FileNotFoundError(f"{first.parent}: no gi.exr; the manifest says the garment is done")
        meta0 = GeometryImage.load(first).meta
        slots = family_slots(root, entries, meta0.resolution, meta0.base_resolution, progress)
    vae_dir = model_folder(vae_folder)
    vae = DiffGIVAE.from_pretrained(vae_dir).to(device).eval()
    frame = trained_data(vae_dir, "frame") or "garment"  # encode positions in the frame the VAE learned
    rows: dict[str, list[torch.Tensor]] = {k: [] for k in ("mean", "logvar", "label", "cond", "placement", "image",
                                                          "garment", "variant")}
    missing = 0  # garments without pattern.json: no placement map
    pending: list[torch.Tensor] = []

    def flush() -> None:
        if pending:
            with torch.no_grad():
                post = vae.encode(torch.stack(pending).to(device))
            rows["mean"].append(post.mean.float().cpu())
            rows["logvar"].append(post.logvar.float().cpu())
            pending.clear()

    resolution, plain = None, 0
    for pos, entry in tqdm(chosen, desc=f"latents ({split})", unit="garment", disable=not progress):
        folder = garment_folder(root, entry)
        if not (folder / "gi.exr").is_file():
            raise FileNotFoundError(f"{folder}: no gi.exr; the manifest says the garment is done")
        gi = GeometryImage.load(folder / "gi.exr")
        if slots is not None:
            gi = _family_gi(folder, gi, slots[entry.get("family", DEFAULT_FAMILY)])
        resolution = resolution or gi.resolution
        if gi.resolution != resolution or resolution % 8:
            raise ValueError(f"{folder}: {gi.resolution}^2, but the split is {resolution}^2 (a multiple of 8)")
        layouts = [gi]
        if variants > 1:
            if (folder / "drape.obj").is_file() and (folder / "pattern.json").is_file():
                rng = np.random.default_rng([seed, pos])
                layouts += _relayouts(folder, gi, variants - 1, rng)
            else:
                plain += 1
        x0 = to_tensor(gi, frame)
        image = front_normals(x0, image_size)  # the 3D surface is the same in every layout
        pattern = load_pattern(folder / "pattern.json") if (folder / "pattern.json").is_file() else None
        missing += pattern is None
        for k, laid in enumerate(layouts):
            x = x0 if k == 0 else to_tensor(laid, frame)
            pending.append(x)
            rows["cond"].append(x[3:4].to(torch.float16))
            rows["placement"].append(placement_of(laid, pattern, frame, folder).to(torch.float16))
            rows["image"].append(image)
            rows["label"].append(torch.tensor(labels.index(entry.get("family", DEFAULT_FAMILY))))
            rows["garment"].append(torch.tensor(pos))
            rows["variant"].append(torch.tensor(k))
            if len(pending) >= batch:
                flush()
    flush()
    if plain:
        print(f"latents: {plain} of {len(chosen)} garments have no drape.obj + pattern.json; they keep their "
              f"stored layout only (no re-lay-out augmentation)", file=sys.stderr)
    tensors = {k: torch.cat(v) if k in ("mean", "logvar") else torch.stack(v) for k, v in rows.items()}
    tensors = {k: v.contiguous() for k, v in tensors.items()}
    shift, scale = latent_stats(tensors["mean"])
    meta = {
        "version": 1, "data_root": str(root.resolve()), "split": split, "variants": variants, "seed": seed,
        "limit": limit, "image_size": image_size, "held_out": list(held_out), "layout": layout,
        "resolution": resolution, "frame": frame,
        "latent_size": int(tensors["mean"].shape[-1]), "rows": int(tensors["mean"].shape[0]),
        "garments": len(chosen), "relaid_out": len(chosen) - plain if variants > 1 else 0,
        "placement_missing": missing,
        "labels": labels, "stats": {"shift": shift, "scale": scale},
        "vae": {"folder": str(vae_dir.resolve()), "config": vae.config,
                "sha256": file_digest(vae_dir / "model.safetensors")},
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / META).unlink(missing_ok=True)  # until the new one is written, the folder holds no cache
    with atomic_path(out / TENSORS) as tmp:
        save_file(tensors, str(tmp))
    if slots is not None:
        from diffgi.garment.family_layout import slots_to_json

        write_text_atomic(out / FAMILY_LAYOUTS, slots_to_json(slots))
    write_text_atomic(out / META, json.dumps(meta, indent=1) + "\n")
    return out


def has_cache(folder: str | os.PathLike[str]) -> bool:
    """Whether ``folder`` holds a complete cache."""
    return (Path(folder) / META).is_file() and (Path(folder) / TENSORS).is_file()


@dataclass
class LatentCache:
    """A loaded cache: its tensors (names as in the module docstring) and ``cache.json`` as ``meta``."""

    tensors: dict[str, torch.Tensor]
    meta: dict

    def __len__(self) -> int:
        return int(self.tensors["mean"].shape[0])

    @property
    def labels(self) -> list[str]:
        """The label vocabulary (class ``i`` is ``labels[i]``)."""
        return list(self.meta["labels"])

    def condition(self, rows, mode: str) -> torch.Tensor:
        """``(B, C, R, R)`` float32 the drape generator's condition (:func:`~diffgi.models.conditioning.
        pattern_condition` in ``mode``) of the cache rows ``rows`` (an index tensor or a slice)."""
        from diffgi.models.conditioning import pattern_condition

        t = self.tensors
        placement = t["placement"][rows].float() if mode == "tsdf+placement" else None
        return pattern_condition(t["cond"][rows].float(), mode, placement)

    def stats(self, device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """``shift`` and ``scale`` as ``(1, C, 1, 1)`` float32 tensors."""
        s = self.meta["stats"]
        return (torch.tensor(s["shift"], device=device).view(1, -1, 1, 1),
                torch.tensor(s["scale"], device=device).view(1, -1, 1, 1))


def load_cache(folder: str | os.PathLike[str]) -> LatentCache:
    """Read a cache folder written by :func:`build_cache`.

    Raises:
        FileNotFoundError: no complete cache there.
        ValueError: a cache whose tensors disagree with its ``cache.json``.
    """
    from safetensors.torch import load_file

    folder = Path(folder)
    if not has_cache(folder):
        raise FileNotFoundError(f"{folder}: no {TENSORS} + {META}; build it with python -m training.latents "
                                f"(or give data.vae to train_generator)")
    meta = json.loads((folder / META).read_text())
    tensors = load_file(str(folder / TENSORS))
    n, r, s = meta["rows"], meta["resolution"], meta["image_size"]
    want = {"mean": (n, 4), "logvar": (n, 4), "label": (n,), "cond": (n, 1, r, r), "image": (n, 3, s, s),
            "garment": (n,), "variant": (n,)}
    for key, shape in want.items():
        if key not in tensors or tuple(tensors[key].shape[: len(shape)]) != shape:
            got = tuple(tensors[key].shape) if key in tensors else None
            raise ValueError(f"{folder}: tensor {key!r} is {got}, cache.json says {shape}; rebuild the cache")
    return LatentCache(tensors, meta)


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="latents", description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (with manifest.json)")
    parser.add_argument("--vae", type=Path, required=True, help="a VAE model folder, checkpoint or run")
    parser.add_argument("--out", type=Path, required=True, help="the cache folder")
    parser.add_argument("--split", default="train", choices=["train", "val", "test", "all"])
    parser.add_argument("--variants", type=int, default=1, help="layouts per garment (re-laid-out copies)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--limit", type=int, default=0, help="at most this many garments (0: all)")
    parser.add_argument("--image-size", type=int, default=224, help="side of the front normal maps")
    parser.add_argument("--held-out", default="", metavar="TAGS",
                        help="comma-separated tags (families, parts) whose garments are left out, e.g. outfit")
    parser.add_argument("--layout", default="stored", choices=list(LAYOUTS),
                        help="stored: each garment's own packing; family: its panels in its family's fixed slots")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args(argv)
    try:
        out = build_cache(args.data, args.vae, args.out, args.split, args.variants, args.seed, args.limit,
                          args.image_size, device=args.device, held_out=split_tags(args.held_out),
                          layout=args.layout)
    except (ValueError, FileNotFoundError) as exc:
        print(f"latents: error: {exc}", file=sys.stderr)
        return 2
    meta = json.loads((out / META).read_text())
    print(f"latents: {meta['rows']} rows ({meta['garments']} garments) -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Flow-matching generators as training and evaluation see them: build, condition, sample, decode.

A generator checkpoint folder (``RUN/checkpoints/step-N/``) holds, besides
``model/``, ``ema/`` and the trainer state, the three files a pipeline needs:

    generator.json      task, boundary condition, VAE folder and weights digest, DINOv2 folder, sizes
    labels.json         the label vocabulary (``names``; index ``len(names)`` is the null class)
    latent_stats.json   per-channel ``shift`` and ``scale``: the model samples ``(z - shift) / scale``

:func:`load_generator` turns such a folder (or its run) into a :class:`Generator`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

from diffgi.flow import noise_like, sample
from diffgi.models.conditioning import CONDITION_CHANNELS, DinoEncoder, LabelVocabulary, pattern_condition
from diffgi.models.dit import ImageDiT, LabelDiT, dit_from_preset
from diffgi.models.unet import UNetTiny, unet_from_preset
from diffgi.models.vae import ENCODER_PREFIXES, DiffGIVAE

TASKS = ("label", "image", "occupancy")
DEFAULT_PRESETS = {"label": "DiT-B/2", "image": "DiT-L/2", "occupancy": "UNet-Tiny"}
CLASSES: dict[str, type[nn.Module]] = {"label": LabelDiT, "image": ImageDiT, "occupancy": UNetTiny}
INFO, LABELS, STATS = "generator.json", "labels.json", "latent_stats.json"


def check_task(task: str) -> str:
    """``task`` if it is one of :data:`TASKS`, else a ValueError naming them."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
    return task


def build_generator(task: str, preset: str, latent_size: int, resolution: int, num_classes: int,
                    cond_dim: int = 0, sizes: dict[str, int] | None = None, condition: str = "tsdf",
                    encoder: dict | None = None) -> nn.Module:
    """A new velocity network for ``task`` (``preset`` empty: :data:`DEFAULT_PRESETS`).

    Args:
        latent_size: latent side ``h`` (the VAE's ``R / 8``).
        resolution: geometry-image side ``R`` (the occupancy UNet's condition size).
        num_classes: real classes of the label DiT.
        cond_dim: token width of the image DiT (the DINOv2 hidden size).
        sizes: DiT ``hidden_size``, ``depth``, ``num_heads``, ``patch_size``, ``mlp_ratio`` that replace
            the preset's (0 keeps it), e.g. ``{"patch_size": 4}`` turns DiT-S/2 into DiT-S/4.
        condition: the occupancy UNet's pattern map (:data:`~diffgi.models.conditioning.CONDITIONS`).
        encoder: the image DiT's own image encoder (:class:`~diffgi.models.image_encoder.ConvImageEncoder`
            arguments; its last width becomes ``cond_dim``), ``None`` for tokens from a DINOv2.

    Raises:
        ValueError: an unknown preset, a UNet preset for a DiT task, sizes for the UNet, or sizes
            that do not fit together.
    """
    preset = preset or DEFAULT_PRESETS[check_task(task)]
    sizes = {k: v for k, v in (sizes or {}).items() if v}
    if task == "occupancy":
        if sizes:
            raise ValueError(f"model.{', model.'.join(sizes)}: DiT sizes; the occupancy UNet takes model.preset only")
        if condition not in CONDITION_CHANNELS:
            raise ValueError(f"data.condition {condition!r}: choose {', '.join(CONDITION_CHANNELS)}")
        return unet_from_preset(preset, latent_size=latent_size, cond_size=resolution,
                                cond_channels=CONDITION_CHANNELS[condition])
    if preset.startswith("UNet"):
        raise ValueError(f"model.preset {preset!r} is a UNet; the {task} task takes a DiT preset (e.g. DiT-B/2)")
    cls = LabelDiT if task == "label" else ImageDiT
    extra = {"num_classes": num_classes} if task == "label" else {"cond_dim": cond_dim}
    if encoder is not None:
        if task != "image":
            raise ValueError(f"an image encoder belongs to the image task, not {task}")
        extra = {"cond_dim": int(list(encoder.get("widths", (32, 64, 128, 192)))[-1]), "encoder": dict(encoder)}
    if not sizes:
        return dit_from_preset(preset, cls, input_size=latent_size, **extra)
    with torch.device("meta"):  # only its config is needed
        config = dit_from_preset(preset, cls, input_size=latent_size, **extra).config
    return cls(**{**config, **sizes})


def init_from(net: nn.Module, path: str | os.PathLike[str]) -> list[str]:
    """Start ``net`` from the (EMA) weights of another generator's checkpoint; returns the widened tensors.

    Tensors of the same shape are copied. A convolution whose input channels grew (the
    occupancy UNet's first pattern-map layer, from a ``tsdf`` to a ``tsdf+placement``
    condition) keeps the old channels' weights and starts the new ones at zero, so the
    widened network computes what the old one did until training moves the new weights.

    Raises:
        FileNotFoundError: no model folder there.
        ValueError: weights of another architecture.
    """
    from safetensors.torch import load_file

    from training.common.checkpoint import model_folder

    old = load_file(str(model_folder(path) / "model.safetensors"))
    state, widened = net.state_dict(), []
    if set(old) != set(state):
        raise ValueError(f"{path}: the checkpoint's tensors are not this network's (missing "
                         f"{sorted(set(state) - set(old))[:3]}, unexpected {sorted(set(old) - set(state))[:3]})")
    for name, new in state.items():
        got = old[name]
        if got.shape == new.shape:
            new.copy_(got)
        elif got.dim() == 4 and got.shape[0] == new.shape[0] and got.shape[2:] == new.shape[2:] \
                and got.shape[1] < new.shape[1]:
            new.zero_()
            new[:, : got.shape[1]] = got
            widened.append(name)
        else:
            raise ValueError(f"{path}: tensor {name} is {tuple(got.shape)}, this network's is {tuple(new.shape)}")
    return widened


def checkpoint_extras(info: dict, labels: list[str], shift: list[float], scale: list[float]) -> dict[str, str]:
    """The text files that go beside ``state.json`` in every checkpoint."""
    return {INFO: json.dumps(info, indent=1) + "\n",
            LABELS: json.dumps({"names": list(labels), "null_index": len(labels)}, indent=1) + "\n",
            STATS: json.dumps({"shift": list(shift), "scale": list(scale)}, indent=1) + "\n"}


def read_extras(folder: str | os.PathLike[str]) -> tuple[dict, list[str], dict]:
    """``(generator.json, label names, latent_stats.json)`` of a checkpoint folder.

    Raises:
        FileNotFoundError: not a generator checkpoint.
    """
    folder = Path(folder)
    for name in (INFO, LABELS, STATS):
        if not (folder / name).is_file():
            raise FileNotFoundError(f"{folder}: no {name}; not a checkpoint of training/train_generator.py")
    return (json.loads((folder / INFO).read_text()), json.loads((folder / LABELS).read_text())["names"],
            json.loads((folder / STATS).read_text()))


def tiny_dino_config(image_size: int) -> dict:
    """A small random DINOv2 (two heads, one layer, 8-pixel patches) for tests and smoke runs."""
    return {"hidden_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2, "intermediate_size": 64,
            "patch_size": 8, "image_size": image_size}


@dataclass
class Generator:
    """A trained generator with everything needed to turn a condition into a geometry image.

    ``shift`` and ``scale`` are ``(1, C, 1, 1)``; ``dino`` is set for the image task on DINOv2 tokens (an image
    DiT with its own encoder has none); ``info`` is
    the checkpoint's ``generator.json`` (sizes, folders) when loaded from one.
    """

    task: str
    model: nn.Module
    vae: DiffGIVAE
    shift: torch.Tensor
    scale: torch.Tensor
    labels: LabelVocabulary
    condition: str = "tsdf"
    dino: DinoEncoder | None = None
    info: dict = field(default_factory=dict)

    @property
    def device(self) -> torch.device:
        """Where the networks and the statistics live."""
        return self.shift.device

    def conditions(self, labels: torch.Tensor | None = None, cond_b1rr: torch.Tensor | None = None,
                   images_b3ss: torch.Tensor | None = None,
                   placement_b3rr: torch.Tensor | None = None) -> tuple[dict, dict | None]:
        """``(cond, uncond)`` model kwargs; ``uncond`` is ``None`` for the occupancy task (no guidance).

        Args:
            labels: ``(B,)`` class indices (label task).
            cond_b1rr: ``(B, 1, R, R)`` TSDF / truncation of the patterns (occupancy task).
            images_b3ss: ``(B, 3, S, S)`` uint8 front normal maps (image task).
            placement_b3rr: ``(B, 3, R, R)`` the panels' drape start positions in the position
                frame (occupancy task with the ``tsdf+placement`` condition).
        """
        dev = self.device
        if self.task == "label":
            if labels is None:
                raise ValueError("the label generator needs labels")
            labels = labels.to(dev)
            return {"labels": labels}, {"labels": self.model.null_labels(len(labels), dev)}
        if self.task == "occupancy":
            if cond_b1rr is None:
                raise ValueError("the occupancy generator needs the pattern's TSDF map")
            return {"occupancy": pattern_condition(cond_b1rr.to(dev), self.condition, placement_b3rr)}, None
        if images_b3ss is None:
            raise ValueError("the image generator needs front normal maps")
        unit = images_b3ss.to(dev).float() / 255.0
        tokens = self.dino.encode(unit) if self.dino is not None else self.model.encode_images(unit)  # (B, N, C)
        return {"tokens": tokens}, {"tokens": ImageDiT.null_tokens(tokens)}

    @torch.no_grad()
    def sample(self, cond: dict, uncond: dict | None, seeds: list[int], steps: int = 32, guidance: float = 1.0,
               method: str = "euler") -> torch.Tensor:
        """VAE latents ``(B, C, h, w)`` (de-normalised) from the noise of one integer seed per sample."""
        size = self.model.config.get("input_size", self.model.config.get("latent_size"))
        noise = torch.cat([noise_like((1, self.shift.shape[1], size, size), s, self.device) for s in seeds])
        use = guidance if uncond is not None else 1.0
        z = sample(self.model, noise, steps, method, cond, uncond, use)
        return z * self.scale + self.shift

    @torch.no_grad()
    def decode(self, z: torch.Tensor, cond_b1rr: torch.Tensor | None = None) -> torch.Tensor:
        """Geometry images ``(B, 4, R, R)`` of latents; the pattern's exact TSDF replaces the decoded one if given."""
        x = self.vae.decode(z.to(self.device))
        if cond_b1rr is not None:
            x[:, 3:4] = cond_b1rr.to(x.device, x.dtype)
        return x


def same_encoder(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two VAE folders (or checkpoints, runs) hold the same encoder weights, bit for bit, so they make
    the same latents; ``False`` if either is missing."""
    from safetensors.torch import load_file

    from training.common.checkpoint import model_folder

    try:
        wa, wb = (load_file(str(model_folder(p) / "model.safetensors")) for p in (a, b))
    except FileNotFoundError:
        return False
    keys = sorted(k for k in wa if k.startswith(ENCODER_PREFIXES))
    return bool(keys) and keys == sorted(k for k in wb if k.startswith(ENCODER_PREFIXES)) and all(
        torch.equal(wa[k], wb[k]) for k in keys)


def load_dino(folder: str | os.PathLike[str], image_size: int, device: torch.device | str = "cpu") -> DinoEncoder:
    """A frozen DINOv2 from a local folder, resizing images to ``image_size``."""
    return DinoEncoder.from_pretrained(folder, image_size=image_size).to(device)


def load_generator(path: str | os.PathLike[str], vae: str | os.PathLike[str] | None = None,
                   dino: str | os.PathLike[str] | None = None, device: torch.device | str = "cpu") -> Generator:
    """The generator of a checkpoint or run (its EMA weights), with its VAE and, for images, its DINOv2.

    Args:
        path: a run folder, a checkpoint folder or its ``ema``/``model`` folder.
        vae: a VAE folder to use instead of the one ``generator.json`` names.
        dino: a DINOv2 folder to use instead of the one ``generator.json`` names.

    Raises:
        FileNotFoundError: no generator checkpoint, VAE or DINOv2 there.
        ValueError: weights that do not fit, or a VAE other than the one the latents came from.
    """
    from diffgi.models.serial import read_config
    from training.common.checkpoint import model_folder
    from training.latents import file_digest

    folder = model_folder(path)
    info, names, stats = read_extras(folder.parent)
    cls = CLASSES[check_task(info["task"])]
    read_config(folder, cls.__name__)
    model = cls.from_pretrained(folder).to(device).eval()
    vae_dir = model_folder(vae or info["vae"])
    vae_model = DiffGIVAE.from_pretrained(vae_dir).to(device).eval()
    if file_digest(vae_dir / "model.safetensors") != info["vae_sha256"] and not same_encoder(vae_dir, info["vae"]):
        raise ValueError(f"{vae_dir}: not the VAE the generator's latents were encoded with ({info['vae']}), nor one "
                         f"with its encoder (a decoder trained on with train.freeze = 'encoder')")
    enc = None
    if info["task"] == "image" and info.get("encoder", "dino") == "dino":
        enc = load_dino(dino or info["dino"], info["dino_size"], device)
    shift = torch.tensor(stats["shift"], device=device).view(1, -1, 1, 1)
    scale = torch.tensor(stats["scale"], device=device).view(1, -1, 1, 1)
    return Generator(info["task"], model, vae_model, shift, scale, LabelVocabulary(names),
                     info.get("condition", "tsdf"), enc, info)

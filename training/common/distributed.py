"""One CPU or many GPUs: torch.distributed set up from the variables ``torchrun`` exports.

    torchrun --nproc_per_node 8 -m training.train_vae --config ...   (one machine, 8 GPUs)
    torchrun --nnodes 2 --node_rank R --master_addr HOST --nproc_per_node 8 -m training.train_vae ...

Without ``WORLD_SIZE`` the script runs as a single process. NCCL is used when
every rank has a GPU, Gloo otherwise (so a multi-process CPU run works too).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class Context:
    """Where this process stands: its rank, the world size and its device."""

    rank: int
    world: int
    local_rank: int
    device: torch.device

    @property
    def main(self) -> bool:
        """Whether this is the process that logs and writes checkpoints."""
        return self.rank == 0


def setup(device: str = "auto") -> Context:
    """Initialise the process group when launched by ``torchrun``; pick the device.

    Args:
        device: ``"auto"`` (this rank's GPU when there is one, else CPU), ``"cpu"`` or ``"cuda"``.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() if device == "auto" else device == "cuda"
    if device not in ("auto", "cpu", "cuda"):
        raise ValueError(f"device {device!r}: choose auto, cpu or cuda")
    if use_cuda and not torch.cuda.is_available():
        raise ValueError("device 'cuda' asked for, but torch sees no GPU")
    dev = torch.device(f"cuda:{local}") if use_cuda else torch.device("cpu")
    if use_cuda:
        torch.cuda.set_device(dev)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
    return Context(rank, world, local, dev)


def wrap(model: torch.nn.Module, ctx: Context) -> torch.nn.Module:
    """``model`` in DistributedDataParallel when there are several ranks, else itself."""
    if ctx.world == 1:
        return model
    return torch.nn.parallel.DistributedDataParallel(
        model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)


def mean_over_ranks(values: dict[str, float], ctx: Context) -> dict[str, float]:
    """The mean of each value over all ranks (the values themselves on one process)."""
    if ctx.world == 1 or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t)
    return {k: float(v) / ctx.world for k, v in zip(keys, t.tolist(), strict=True)}


def barrier(ctx: Context) -> None:
    """Wait for every rank (a no-op on one process)."""
    if ctx.world > 1:
        dist.barrier()


def teardown() -> None:
    """Leave the process group if one was set up."""
    if dist.is_initialized():
        dist.destroy_process_group()

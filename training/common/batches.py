"""Batches that are a pure function of (seed, step): exact resume and DDP sharding without a sampler state.

The global batch of step ``s`` is ``world * batch`` consecutive entries of an
endless stream of epochs, each epoch a permutation of the dataset seeded by
``(seed, epoch)``; rank ``r`` takes its own ``batch`` of them. A run resumed
at step ``s`` sees exactly the batches the uninterrupted run would have seen.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch.utils.data import Sampler


def _epoch_order(n: int, seed: int, epoch: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    return torch.randperm(n, generator=g)


class StepBatchSampler(Sampler[list]):
    """The batches of steps ``start .. stop - 1`` for one rank (a ``batch_sampler`` for a DataLoader)."""

    def __init__(self, n: int, batch: int, start: int, stop: int, seed: int = 0, rank: int = 0,
                 world: int = 1, rot90: bool = False) -> None:
        if batch < 1:
            raise ValueError(f"batch size must be at least 1, got {batch}")
        if n < 1:
            raise ValueError("the training split is empty; make a dataset first (training/make_dataset.py)")
        self.n, self.batch, self.start, self.stop = n, batch, start, stop
        self.seed, self.rank, self.world, self.rot90 = seed, rank, world, rot90
        self._orders: dict[int, torch.Tensor] = {}

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def __iter__(self) -> Iterator[list[int]]:
        glob = self.batch * self.world
        for step in range(self.start, self.stop):
            first = step * glob + self.rank * self.batch
            idx = []
            for pos in range(first, first + self.batch):
                epoch, k = divmod(pos, self.n)
                if epoch not in self._orders:
                    self._orders = {epoch: _epoch_order(self.n, self.seed, epoch), **{
                        e: o for e, o in self._orders.items() if e >= epoch - 1}}
                i = int(self._orders[epoch][k])
                idx.append((i, (pos * 2654435761 + self.seed) % 4) if self.rot90 else i)
            yield idx


def step_indices(n: int, batch: int, step: int, seed: int = 0, rank: int = 0, world: int = 1,
                 rot90: bool = False) -> list:
    """The dataset entries rank ``rank`` trains on at ``step``."""
    return next(iter(StepBatchSampler(n, batch, step, step + 1, seed, rank, world, rot90)))

"""Exponential moving average of a model's weights, kept in a frozen copy of the model."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """``shadow = decay_t * shadow + (1 - decay_t) * weights`` after every step.

    ``decay_t = min(decay, (1 + n) / (10 + n))`` after ``n`` updates, so the
    average is not dominated by the random initial weights early on. Buffers
    (e.g. norm statistics) are copied, not averaged.
    """

    def __init__(self, model: nn.Module, decay: float = 0.999) -> None:
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"EMA decay must be in [0, 1), got {decay}")
        self.decay = decay
        self.updates = 0
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """Fold the current weights of ``model`` (the same architecture) into the average."""
        d = min(self.decay, (1 + self.updates) / (10 + self.updates))
        for shadow, p in zip(self.model.parameters(), model.parameters(), strict=True):
            shadow.lerp_(p.detach(), 1.0 - d)
        for shadow, b in zip(self.model.buffers(), model.buffers(), strict=True):
            shadow.copy_(b)
        self.updates += 1

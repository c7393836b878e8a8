"""The learning-rate schedule the trainers share: a linear warm-up, then a cosine decay to a floor."""

from __future__ import annotations

import math


def warmup_cosine(lr: float, warmup: int, steps: int, step: int, floor: float) -> float:
    """The learning rate at ``step``: linear from ``lr / warmup`` to ``lr`` over ``warmup`` steps, then a cosine to
    ``floor * lr`` at ``steps`` (held there after)."""
    if step < warmup:
        return lr * (step + 1) / warmup
    frac = (step - warmup) / max(1, steps - warmup)
    return lr * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, frac))))

"""Flow matching on the linear (rectified) path, kept apart from any network.

Convention: ``t = 0`` is noise ``x0 ~ N(0, I)``, ``t = 1`` is data ``x1``; the path is
``x_t = (1 - t) x0 + t x1`` with velocity target ``dx_t = x1 - x0``. Every network follows the
contract ``model(x, t, **cond) -> velocity`` with ``x (B, C, H, W)`` and ``t (B,)`` in ``[0, 1]``.

- :class:`LinearPath` samples the path (after facebookresearch/flow_matching).
- :func:`sample_time` draws logit-normal times, :func:`flow_loss` is the training loss.
- :func:`sample` integrates the ODE from ``t = 0`` to ``t = 1`` (Euler or Heun), with classifier-free
  guidance in one batched call and masked (inpainting) sampling; :func:`noise_like` makes the initial
  noise from an integer seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import torch

Model = Callable[..., torch.Tensor]


@dataclass(frozen=True)
class PathSample:
    """A point on the path: ``x_t`` and ``dx_t`` shaped like the data, ``t`` of shape ``(B,)``."""

    x_t: torch.Tensor
    dx_t: torch.Tensor
    t: torch.Tensor


class LinearPath:
    """The rectified path ``x_t = (1 - t) x0 + t x1``, ``dx_t = x1 - x0``."""

    def sample(self, x0: torch.Tensor, x1: torch.Tensor, t: torch.Tensor) -> PathSample:
        """Points on the path.

        Args:
            x0: noise ``(B, ...)``.
            x1: data, same shape as ``x0``.
            t: times ``(B,)`` in ``[0, 1]``.
        """
        if x0.shape != x1.shape:
            raise ValueError(f"x0 and x1 must have the same shape, got {tuple(x0.shape)} and {tuple(x1.shape)}")
        if t.dim() != 1 or t.shape[0] != x0.shape[0]:
            raise ValueError(f"t must be (B,) with B = {x0.shape[0]}, got {tuple(t.shape)}")
        t_b = t.view(-1, *([1] * (x0.dim() - 1)))
        return PathSample(x_t=(1 - t_b) * x0 + t_b * x1, dx_t=x1 - x0, t=t)


def sample_time(
    batch: int,
    generator: torch.Generator | None = None,
    mean: float = 0.0,
    std: float = 1.0,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Logit-normal times ``sigmoid(N(mean, std^2))``, shape ``(batch,)``, in ``(0, 1)``.

    ``device`` defaults to the generator's device (CPU without one).
    """
    if device is None:
        device = generator.device if generator is not None else "cpu"
    z = torch.randn(batch, generator=generator, device=device, dtype=dtype)
    return torch.sigmoid(z * std + mean)


def flow_loss(
    model: Model,
    x1: torch.Tensor,
    cond: dict[str, Any] | None = None,
    generator: torch.Generator | None = None,
    weight_mask: torch.Tensor | None = None,
    *,
    time_mean: float = 0.0,
    time_std: float = 1.0,
) -> torch.Tensor:
    """Conditional flow-matching loss: MSE between ``model(x_t, t, **cond)`` and ``x1 - x0``.

    ``x0 ~ N(0, I)`` is drawn first, then ``t`` logit-normal, both from ``generator`` (the global RNG
    without one).

    Args:
        model: the velocity network.
        x1: data ``(B, C, H, W)``.
        cond: conditioning kwargs passed to the model.
        generator: RNG for noise and times; on ``x1``'s device.
        weight_mask: optional per-pixel weights ``(B, 1, H, W)`` or ``(B, C, H, W)``; the loss is then
            ``sum(w * err) / sum(w)`` over all elements (``w`` broadcast over channels), 0 when all weights are 0.
        time_mean: mean of the logit-normal time.
        time_std: standard deviation of the logit-normal time.

    Returns:
        The scalar loss.
    """
    x0 = torch.randn(x1.shape, generator=generator, device=x1.device, dtype=x1.dtype)
    t = sample_time(x1.shape[0], generator, time_mean, time_std, device=x1.device, dtype=x1.dtype)
    ps = LinearPath().sample(x0, x1, t)
    v = model(ps.x_t, ps.t, **(cond or {}))
    if v.shape != x1.shape:
        raise ValueError(f"model returned shape {tuple(v.shape)}, expected {tuple(x1.shape)}")
    err = (v - ps.dx_t).square()
    if weight_mask is None:
        return err.mean()
    _check_pixel_mask(weight_mask, x1, "weight_mask")
    w = weight_mask.to(err.dtype).expand_as(err)
    return (w * err).sum() / w.sum().clamp_min(torch.finfo(err.dtype).tiny)


def noise_like(
    shape: tuple[int, ...] | torch.Size,
    seed: int,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Standard normal noise from an integer seed, without touching the global RNG.

    The noise is drawn in float32 by a private CPU generator and then moved to ``device``/``dtype``,
    so a seed gives the same noise on every device.
    """
    g = torch.Generator(device="cpu").manual_seed(int(seed))
    return torch.randn(tuple(shape), generator=g, dtype=torch.float32).to(device=device, dtype=dtype)


def _check_pixel_mask(m: torch.Tensor, x: torch.Tensor, name: str) -> None:
    ok = x.dim() >= 2 and m.dim() == x.dim() and m.shape[0] == x.shape[0] and m.shape[2:] == x.shape[2:]
    if not ok or m.shape[1] not in (1, x.shape[1]):
        raise ValueError(f"{name} must be (B, 1, ...) or {tuple(x.shape)}, got {tuple(m.shape)}")


def _check_cond(cond: Mapping[str, Any], batch: int, name: str) -> None:
    for k, v in cond.items():
        if isinstance(v, torch.Tensor) and (v.dim() == 0 or v.shape[0] != batch):
            raise ValueError(f"{name}[{k!r}] must have batch size {batch}, got shape {tuple(v.shape)}")


def _cfg_kwargs(cond: Mapping[str, Any], uncond: Mapping[str, Any]) -> dict[str, Any]:
    """``cond`` and ``uncond`` joined along the batch (cond first); non-tensors must be equal."""
    if set(cond) != set(uncond):
        raise ValueError(f"cond and uncond must have the same keys, got {sorted(cond)} and {sorted(uncond)}")
    out = {}
    for k, c in cond.items():
        u = uncond[k]
        if isinstance(c, torch.Tensor) and isinstance(u, torch.Tensor):
            if c.shape[1:] != u.shape[1:]:
                raise ValueError(f"cond[{k!r}] {tuple(c.shape)} and uncond[{k!r}] {tuple(u.shape)} differ in shape")
            out[k] = torch.cat([c, u.to(c.dtype)])
        elif isinstance(c, torch.Tensor) or isinstance(u, torch.Tensor) or c != u:
            raise ValueError(f"cond[{k!r}] and uncond[{k!r}] must both be tensors, or equal non-tensor values")
        else:
            out[k] = c
    return out


@torch.no_grad()
def sample(
    model: Model,
    noise: torch.Tensor,
    steps: int = 32,
    method: str = "euler",
    cond: dict[str, Any] | None = None,
    uncond: dict[str, Any] | None = None,
    guidance: float = 1.0,
    mask: torch.Tensor | None = None,
    reference: torch.Tensor | None = None,
    callback: Callable[[int, float, torch.Tensor], None] | None = None,
) -> torch.Tensor:
    """Integrate ``dx/dt = model(x, t, **cond)`` from ``t = 0`` (``noise``) to ``t = 1`` on a uniform grid.

    Runs under ``torch.no_grad()``. The result depends only on the inputs: the same ``noise`` gives a
    bitwise identical output (on the same device), and no RNG is used.

    - ``"euler"``: one model call per step. ``"heun"``: second order, a predictor (Euler) and a corrector
      (trapezoid) on every step including the last (the linear path's velocity is finite at ``t = 1``),
      two calls per step.
    - Classifier-free guidance: with ``guidance != 1``, ``cond`` and ``uncond`` are joined along the batch
      and evaluated in one call; ``v = v_u + guidance * (v_c - v_u)``. ``guidance == 1`` makes one call on
      ``cond`` alone and ignores ``uncond``.
    - Masked sampling: where ``mask == 0`` the state is replaced, after every step and at the Heun
      predictor, by ``(1 - t) * noise + t * reference`` (the reference pushed along the same path with the
      same noise); at ``t = 1`` it is ``reference`` itself, so the output equals ``reference`` bitwise there.

    Args:
        model: the velocity network ``model(x, t, **cond)``, ``t`` of shape ``(B,)`` and ``noise``'s dtype.
        noise: initial state ``(B, C, H, W)`` at ``t = 0``, e.g. from :func:`noise_like`.
        steps: number of steps, at least 1.
        method: ``"euler"`` or ``"heun"``.
        cond: conditioning kwargs; tensors must have batch size ``B``.
        uncond: the null conditioning, same keys as ``cond``; required when ``guidance != 1``.
        guidance: classifier-free guidance weight.
        mask: ``(B, 1, H, W)`` or ``(B, C, H, W)`` in ``{0, 1}``, 1 = region to regenerate.
        reference: clean latent ``(B, C, H, W)`` kept where ``mask == 0``; required with ``mask``.
        callback: called as ``callback(step_index, t, x)`` after each step with the new time and state.

    Returns:
        The sample at ``t = 1``, shaped like ``noise``.
    """
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    if method not in ("euler", "heun"):
        raise ValueError(f"unknown method {method!r}; choose 'euler' or 'heun'")
    if not math.isfinite(guidance):
        raise ValueError(f"guidance must be finite, got {guidance}")
    batch = noise.shape[0]
    cond = dict(cond or {})
    _check_cond(cond, batch, "cond")
    use_cfg = guidance != 1.0
    if use_cfg:
        if uncond is None:
            raise ValueError(f"guidance={guidance} needs uncond (the null conditioning); pass uncond or guidance=1")
        _check_cond(uncond, batch, "uncond")
        kwargs = _cfg_kwargs(cond, uncond)
    else:
        kwargs = cond
    if (mask is None) != (reference is None):
        raise ValueError("mask and reference must be given together")
    keep = None
    if mask is not None:
        _check_pixel_mask(mask, noise, "mask")
        if reference.shape != noise.shape:
            raise ValueError(f"reference must be shaped like noise {tuple(noise.shape)}, got {tuple(reference.shape)}")
        if not ((mask == 0) | (mask == 1)).all():
            raise ValueError("mask must contain only 0 (keep reference) and 1 (regenerate)")
        keep = mask == 0
        reference = reference.to(noise.dtype)

    def velocity(x: torch.Tensor, t: float) -> torch.Tensor:
        if use_cfg:
            v = model(torch.cat([x, x]), noise.new_full((2 * batch,), t), **kwargs)
            if v.shape != (2 * batch, *x.shape[1:]):
                raise ValueError(f"model returned shape {tuple(v.shape)}, expected {(2 * batch, *x.shape[1:])}")
            v_c, v_u = v.chunk(2)
            return v_u + guidance * (v_c - v_u)
        v = model(x, noise.new_full((batch,), t), **kwargs)
        if v.shape != x.shape:
            raise ValueError(f"model returned shape {tuple(v.shape)}, expected {tuple(x.shape)}")
        return v

    def project(x: torch.Tensor, t: float) -> torch.Tensor:
        if keep is None:
            return x
        known = reference if t >= 1.0 else (1 - t) * noise + t * reference
        return torch.where(keep, known, x)

    grid = [i / steps for i in range(steps + 1)]  # grid[-1] == 1.0 exactly
    x = noise
    for i in range(steps):
        t0, t1 = grid[i], grid[i + 1]
        dt = t1 - t0
        v0 = velocity(x, t0)
        if method == "euler":
            x = x + dt * v0
        else:
            x_pred = project(x + dt * v0, t1)
            x = x + (0.5 * dt) * (v0 + velocity(x_pred, t1))
        x = project(x, t1)
        if callback is not None:
            callback(i, t1, x)
    return x

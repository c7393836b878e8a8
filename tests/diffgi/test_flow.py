"""Flow matching: path, time sampling, loss, and the Euler/Heun sampler (CFG, seeds, masks)."""

from __future__ import annotations

import pytest
import torch

from diffgi.flow import LinearPath, flow_loss, noise_like, sample, sample_time

MU, S = 1.5, 0.5


def gaussian_velocity(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Exact marginal velocity of the linear path from N(0, I) to N(MU, S^2 I).

    x_t ~ N(t MU, var_t) with var_t = (1 - t)^2 + t^2 S^2 and Cov(x1 - x0, x_t) = t S^2 - (1 - t),
    so E[x1 - x0 | x_t] = MU + (t S^2 - (1 - t)) / var_t * (x_t - t MU). Its flow maps z to MU + S z.
    """
    t = t.view(-1, 1, 1, 1).to(x.dtype)
    var = (1 - t) ** 2 + t**2 * S**2
    return MU + (t * S**2 - (1 - t)) / var * (x - t * MU)


def coupled_velocity(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """The Gaussian velocity plus a term in the spatial mean, so every pixel sees the whole image."""
    return gaussian_velocity(x, t) + 0.5 * x.mean(dim=(2, 3), keepdim=True)


class Counting:
    """A model ``v = x * (1 + label) + t``, elementwise per sample, that records its calls."""

    def __init__(self):
        self.calls: list[tuple[int, torch.Tensor]] = []

    def __call__(self, x: torch.Tensor, t: torch.Tensor, label: torch.Tensor | None = None) -> torch.Tensor:
        self.calls.append((x.shape[0], t.clone()))
        scale = 1.0 if label is None else 1.0 + label.to(x.dtype).view(-1, 1, 1, 1)
        return 0.3 * x * scale + t.view(-1, 1, 1, 1) - 0.5


def test_linear_path_endpoints_and_velocity():
    g = torch.Generator().manual_seed(0)
    x0, x1 = torch.randn(3, 2, 4, 4, generator=g), torch.randn(3, 2, 4, 4, generator=g)
    path = LinearPath()
    assert torch.equal(path.sample(x0, x1, torch.zeros(3)).x_t, x0)
    assert torch.equal(path.sample(x0, x1, torch.ones(3)).x_t, x1)
    ps = path.sample(x0, x1, torch.tensor([0.0, 0.25, 1.0]))
    assert torch.equal(ps.dx_t, x1 - x0)
    assert torch.allclose(ps.x_t[1], 0.75 * x0[1] + 0.25 * x1[1])
    with pytest.raises(ValueError, match="t must be"):
        path.sample(x0, x1, torch.zeros(2))


def test_sample_time_logit_normal_and_deterministic():
    t = sample_time(20000, torch.Generator().manual_seed(1), mean=0.5, std=0.8)
    assert t.shape == (20000,) and t.dtype == torch.float32
    assert bool((t > 0).all() and (t < 1).all())
    logit = torch.logit(t.double())
    assert abs(logit.mean().item() - 0.5) < 0.03
    assert abs(logit.std().item() - 0.8) < 0.03
    a = sample_time(8, torch.Generator().manual_seed(3))
    assert torch.equal(a, sample_time(8, torch.Generator().manual_seed(3)))
    assert not torch.equal(a, sample_time(8, torch.Generator().manual_seed(4)))


def test_heun_reproduces_gaussian_and_beats_euler():
    z = noise_like((1024, 1, 2, 2), seed=0, dtype=torch.float64)
    exact = MU + S * z
    out = sample(gaussian_velocity, z, steps=16, method="heun")
    assert abs(out.mean().item() - MU) < 0.03 and abs(out.std().item() - S) < 0.03
    assert (out - exact).abs().max().item() < 5e-3

    def err(method: str, steps: int) -> float:
        return (sample(gaussian_velocity, z, steps=steps, method=method) - exact).abs().max().item()

    assert err("heun", 4) < 0.2 * err("euler", 4)
    assert err("euler", 16) / err("euler", 32) == pytest.approx(2.0, abs=0.5)  # first order
    assert err("heun", 16) / err("heun", 32) > 3.0  # second order


def test_heun_makes_two_calls_per_step_and_callback_sees_grid():
    model, seen = Counting(), []
    sample(model, torch.zeros(2, 1, 2, 2), steps=4, method="heun", callback=lambda i, t, x: seen.append((i, t)))
    assert len(model.calls) == 8
    assert seen == [(0, 0.25), (1, 0.5), (2, 0.75), (3, 1.0)]
    assert torch.equal(model.calls[-1][1], torch.ones(2))  # the last step's corrector runs at t = 1


def test_seed_determinism_and_global_rng_untouched():
    state = torch.get_rng_state()
    a = sample(gaussian_velocity, noise_like((2, 4, 8, 8), 7), steps=3, method="heun")
    b = sample(gaussian_velocity, noise_like((2, 4, 8, 8), 7), steps=3, method="heun")
    c = sample(gaussian_velocity, noise_like((2, 4, 8, 8), 8), steps=3, method="heun")
    assert torch.equal(torch.get_rng_state(), state)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    assert noise_like((2, 3), 7, dtype=torch.float64).dtype == torch.float64


def test_guidance_one_is_conditional_only_with_one_call_per_step():
    x = noise_like((2, 1, 3, 3), 0)
    label, null = torch.tensor([1, 2]), torch.tensor([0, 0])
    ref_model, cfg_model = Counting(), Counting()
    ref = sample(ref_model, x, steps=3, cond={"label": label})
    out = sample(cfg_model, x, steps=3, cond={"label": label}, uncond={"label": null}, guidance=1.0)
    assert torch.equal(out, ref)
    assert [n for n, _ in cfg_model.calls] == [2, 2, 2]


def test_cfg_batched_equals_two_separate_calls():
    x = noise_like((2, 1, 3, 3), 0)
    label, null, w, steps = torch.tensor([1, 2]), torch.tensor([0, 0]), 3.0, 4
    model = Counting()
    out = sample(model, x, steps=steps, cond={"label": label}, uncond={"label": null}, guidance=w)
    assert [n for n, _ in model.calls] == [4] * steps  # one batched call of 2B per step
    ref, plain = x.clone(), Counting()
    for i in range(steps):
        t = torch.full((2,), i / steps)
        v_c, v_u = plain(ref, t, label=label), plain(ref, t, label=null)
        ref = ref + (1 / steps) * (v_u + w * (v_c - v_u))
    assert torch.allclose(out, ref, atol=1e-6)
    assert not torch.allclose(out, sample(Counting(), x, steps=steps, cond={"label": label}), atol=1e-3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"guidance": 2.0, "cond": {"label": torch.tensor([1, 2])}}, "needs uncond"),
        ({"guidance": 2.0, "cond": {"label": torch.ones(2)}, "uncond": {"y": torch.zeros(2)}}, "same keys"),
        ({"cond": {"label": torch.tensor([1, 2, 3])}}, "batch size 2"),
        ({"steps": 0}, "steps"),
        ({"method": "rk4"}, "unknown method"),
        ({"mask": torch.ones(2, 1, 3, 3)}, "together"),
        ({"mask": torch.ones(2, 1, 3, 3), "reference": torch.zeros(2, 1, 3, 4)}, "reference must be"),
        ({"mask": torch.ones(2, 2, 3, 3), "reference": torch.zeros(2, 1, 3, 3)}, "mask must be"),
        ({"mask": torch.full((2, 1, 3, 3), 0.5), "reference": torch.zeros(2, 1, 3, 3)}, "only 0"),
    ],
)
def test_sample_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sample(Counting(), torch.zeros(2, 1, 3, 3), **kwargs)


def test_sample_rejects_wrong_model_output():
    with pytest.raises(ValueError, match="model returned shape"):
        sample(lambda x, t: x[:, :1], torch.zeros(2, 2, 3, 3))


@pytest.mark.parametrize("method", ["euler", "heun"])
def test_masked_sampling_keeps_reference_exactly(method):
    noise = noise_like((2, 4, 6, 6), 1)
    reference = noise_like((2, 4, 6, 6), 2) * 0.7 + 0.1
    mask = torch.zeros(2, 1, 6, 6)
    mask[:, :, 1:4, 2:5] = 1
    out = sample(coupled_velocity, noise, steps=5, method=method, mask=mask, reference=reference)
    keep = (mask == 0).expand_as(out)
    assert torch.equal(out[keep], reference[keep])
    assert not torch.allclose(out[~keep], reference[~keep], atol=1e-2)
    free = sample(coupled_velocity, noise, steps=5, method=method)
    assert not torch.allclose(out[~keep], free[~keep], atol=1e-3)  # the kept context changes the regenerated region
    none = sample(coupled_velocity, noise, steps=5, method=method, mask=torch.zeros(2, 4, 6, 6), reference=reference)
    assert torch.equal(none, reference)


def test_masked_sampling_intermediate_states_follow_the_path():
    noise, reference = noise_like((1, 2, 4, 4), 3), noise_like((1, 2, 4, 4), 4)
    mask = torch.zeros(1, 1, 4, 4, dtype=torch.bool)
    mask[..., :2] = True
    states = {}
    sample(gaussian_velocity, noise, 4, mask=mask, reference=reference, callback=lambda i, t, x: states.update({t: x}))
    keep = (~mask).expand_as(noise)
    for t, x in states.items():
        assert torch.allclose(x[keep], ((1 - t) * noise + t * reference)[keep])


class TinyNet(torch.nn.Module):
    """Conv velocity net with the time as an extra input channel."""

    def __init__(self, channels: int = 2):
        super().__init__()
        conv = torch.nn.Conv2d
        self.net = torch.nn.Sequential(
            conv(channels + 1, 32, 3, padding=1), torch.nn.SiLU(), conv(32, channels, 3, padding=1)
        )

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        t_map = t.view(-1, 1, 1, 1).expand(-1, 1, *x.shape[2:])
        return self.net(torch.cat([x, t_map], dim=1))


def test_flow_loss_trains_tiny_model():
    torch.manual_seed(0)
    data = 2.0 + 0.3 * torch.randn(8, 2, 6, 6, generator=torch.Generator().manual_seed(5))
    model = TinyNet()
    batch = data.repeat(8, 1, 1, 1)

    def eval_loss() -> float:
        with torch.no_grad():
            return flow_loss(model, batch, generator=torch.Generator().manual_seed(123)).item()

    before = eval_loss()
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(9)
    for _ in range(80):
        opt.zero_grad()
        loss = flow_loss(model, data, generator=g)
        loss.backward()
        assert all(torch.isfinite(p.grad).all() for p in model.parameters())
        opt.step()
    assert eval_loss() < 0.4 * before


def test_flow_loss_weight_mask():
    x1 = noise_like((2, 2, 4, 4), 0)
    model = TinyNet()
    mask = torch.zeros(2, 1, 4, 4)
    mask[..., :2] = 1

    def loss(m, weight_mask=None):
        return flow_loss(m, x1, generator=torch.Generator().manual_seed(1), weight_mask=weight_mask)

    assert torch.allclose(loss(model, torch.ones(2, 1, 4, 4)), loss(model))
    spoiled = lambda x, t: model(x, t) + 100.0 * (1 - mask)  # noqa: E731 - wrong only where the weight is 0
    assert torch.allclose(loss(spoiled, mask), loss(model, mask))
    assert not torch.allclose(loss(spoiled), loss(model))
    zero = loss(model, torch.zeros(2, 1, 4, 4))
    assert zero.item() == 0.0 and torch.isfinite(zero)
    with pytest.raises(ValueError, match="weight_mask"):
        loss(model, torch.ones(2, 1, 4))


def test_flow_loss_passes_cond_and_times_in_unit_interval():
    model = Counting()
    flow_loss(model, torch.zeros(3, 1, 2, 2), cond={"label": torch.tensor([0, 1, 2])}, generator=torch.Generator())
    ((n, t),) = model.calls
    assert n == 3 and t.shape == (3,) and bool(((t > 0) & (t < 1)).all())

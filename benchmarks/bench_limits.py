"""How fast the shipped networks could run on this CPU at best: their arithmetic against the machine's own peak.

    python benchmarks/bench_limits.py [--weights DIR] [--threads 1,2]

Counts the floating-point operations of one evaluation of each network of the shipped drape pipeline
(``torch.utils.flop_counter``: convolutions, matrix products, attention) and measures, in the same run, what this
machine's cores reach on the densest work there is (a 2048^2 float32 matrix product by torch) and on the networks
themselves (by ONNX Runtime, as the pipeline runs them). The floor of a drape's network time is its operations
over the matrix-product rate: no runtime on these cores does better without doing less arithmetic. Printed per
network and thread count, then for the app's preview (2 steps of one sample, one decode) and the full drape
(``ensemble`` samples x ``steps`` steps, one decode), beside the issue's targets.
"""

from __future__ import annotations

import argparse
import time

import torch
from _timing import median_ms
from torch.utils.flop_counter import FlopCounterMode

from diffgi.pipeline import DrapePipeline, default_weights


def flops(fn, *args) -> float:
    """The floating-point operations of ``fn(*args)`` (a multiply-add counts two)."""
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        fn(*args)
    return float(counter.get_total_flops())


def matmul_rate(threads: int, n: int = 2048) -> float:
    """GFLOP/s of an ``n x n`` float32 matrix product on ``threads`` threads (median of 5)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        ms = median_ms(lambda: a @ b, 5)
    finally:
        torch.set_num_threads(before)
    return 2 * n ** 3 / (ms * 1e-3) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", help="a DrapePipeline folder (default: the shipped one)")
    parser.add_argument("--threads", default="1,2", help="thread counts measured (default 1,2)")
    args = parser.parse_args()
    pipe = DrapePipeline.from_pretrained(args.weights or default_weights() / "drape")
    c = pipe.config
    h = c.resolution // 8
    cond = pipe._probe_condition()["occupancy"][:1]
    z1 = torch.randn(1, 4, h, h)
    zk = torch.randn(c.ensemble, 4, h, h)
    t1, tk = torch.full((1,), 0.5), torch.full((c.ensemble,), 0.5)
    condk = cond.expand(c.ensemble, -1, -1, -1)
    raw = pipe._raw(z1)
    nets = {
        "UNet, 1 sample": (lambda: pipe.generator(z1, t1, occupancy=cond),
                           lambda: pipe.runtime.velocity(z1, t1, occupancy=cond)),
        f"UNet, {c.ensemble} samples": (lambda: pipe.generator(zk, tk, occupancy=condk),
                                        lambda: pipe.runtime.velocity(zk, tk, occupancy=condk)),
        "VAE decoder": (lambda: pipe.vae.decode(raw), lambda: pipe.runtime.decode(raw)),
    }
    if pipe.preview is not None:
        nets["preview decoder"] = (lambda: pipe.preview(raw), lambda: pipe._decode_preview(z1))
    counts = {name: flops(f) for name, (f, _) in nets.items()}
    threads = [int(t) for t in args.threads.split(",") if t.strip()]
    print(f"Network arithmetic against this machine's peak; runtime {pipe.runtime.name}; {time.strftime('%H:%M')}")
    measured: dict[tuple[str, int], float] = {}
    for n in threads:
        peak = matmul_rate(n)
        print(f"\n{n} thread(s): 2048^2 matrix product {peak:.1f} GFLOP/s")
        print(f"  {'network':24s} {'GFLOP':>7s} {'floor ms':>9s} {'measured ms':>12s} {'GFLOP/s':>8s} {'of peak':>8s}")
        before = torch.get_num_threads()
        torch.set_num_threads(n)
        try:
            for name, (_, run) in nets.items():
                ms = median_ms(run, 5)
                measured[name, n] = ms
                g = counts[name] / 1e9
                print(f"  {name:24s} {g:7.2f} {g / peak * 1e3:9.1f} {ms:12.1f} {g / (ms * 1e-3):8.1f} "
                      f"{g / (ms * 1e-3) / peak:8.0%}")
        finally:
            torch.set_num_threads(before)
        one, many, dec = counts["UNet, 1 sample"], counts[f"UNet, {c.ensemble} samples"], counts["VAE decoder"]
        quick_dec = counts.get("preview decoder", dec)
        for label, total, ms, target in (
                ("preview: 2 steps + decode", 2 * one + quick_dec,
                 2 * measured["UNet, 1 sample", n] + measured["preview decoder" if "preview decoder" in counts
                                                              else "VAE decoder", n], 250),
                (f"full: {c.ensemble} x {c.steps} steps + decode", c.steps * many + dec,
                 c.steps * measured[f"UNet, {c.ensemble} samples", n] + measured["VAE decoder", n], 600)):
            print(f"  {label:34s} floor {total / 1e9 / peak * 1e3:6.0f} ms, measured networks {ms:6.0f} ms "
                  f"(the drape's target {target} ms, all stages)")


if __name__ == "__main__":
    main()

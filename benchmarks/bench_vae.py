"""DiffGI-VAE decode time per layout and one training step with the normal loss, on this machine's CPU.

    python benchmarks/bench_vae.py [--repeats 5] [--skip-sd15]

Decodes a 32x32x4 latent to a 256^2 geometry image with each layout (the
``small`` one is the embedded default), then times one training step of the
``small`` layout (forward + backward, batch 4, with L_normal through DMS and
the renderer) and reports its peak resident memory. Reference: the ``sd15``
decode, measured in the same run. Target: ``small`` decode <= 150 ms.
"""

from __future__ import annotations

import argparse
import resource

import torch
from _timing import median_ms

from diffgi.models.vae import DiffGIVAE
from diffgi.models.vae_loss import vae_loss


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-sd15", action="store_true", help="leave out the slow sd15 reference")
    args = parser.parse_args()
    torch.manual_seed(0)
    z = torch.randn(1, 4, 32, 32)
    results = {}
    for layout in ("small",) + (() if args.skip_sd15 else ("sd15",)):
        vae = DiffGIVAE(layout).eval()
        with torch.no_grad():
            results[layout] = median_ms(lambda v=vae: v.decode(z), args.repeats)
    ref = results.get("sd15")
    print(f"torch threads {torch.get_num_threads()}; decode 1 x 32x32x4 -> 256^2x4, median of {args.repeats}")
    for layout, ms in results.items():
        ratio = f" = {ms / ref:.3f}x sd15" if ref else ""
        target = " (target <= 150 ms: " + ("met)" if ms <= 150 else "missed)") if layout == "small" else ""
        print(f"  {layout:6s} {ms:8.1f} ms{ratio}{target}")

    vae = DiffGIVAE("small").train()
    opt = torch.optim.AdamW(vae.parameters(), lr=1e-4)
    x = torch.randn(4, 4, 256, 256) * 0.3
    x[:, 3] = torch.linspace(-1, 1, 256)[None, :, None] * -torch.linspace(-1, 1, 256)[None, None, :]

    def step():
        opt.zero_grad()
        recon, post = vae(x)
        loss = vae_loss(recon, x, post, l_normal=0.1, render_size=128)["total"]
        loss.backward()
        opt.step()

    step_ms = median_ms(step, max(2, args.repeats // 2))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"training step (small, batch 4, 256^2, with L_normal): {step_ms / 1e3:.2f} s; peak RSS {peak_mb:.0f} MB")


if __name__ == "__main__":
    main()

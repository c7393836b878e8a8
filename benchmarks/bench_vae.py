"""DiffGI-VAE decode time per layout and one training step with the normal loss, on this machine's CPU.

    python benchmarks/bench_vae.py [--repeats 5] [--skip-sd15]

Times one training step of the ``small`` layout (forward + backward + AdamW,
batch 4 of real 256^2 geometry images) with and without L_normal (DMS and
the 4-view renderer at 128^2; reference: the step without it) and reports the
peak resident memory, then decodes a 32x32x4 latent to 256^2 with each layout
(reference: the ``sd15`` decode, same run), and ``small`` again with the sub-pixel upsampling the
pipelines decode with. Target: ``small`` decode <= 150 ms.
"""

from __future__ import annotations

import argparse
import resource

import torch
from _timing import median_ms

from diffgi.convert import mesh_to_gi
from diffgi.models.gi_tensor import to_tensor
from diffgi.models.vae import DiffGIVAE
from diffgi.models.vae_loss import vae_loss
from diffgi.shapes import skirt_mesh


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _training_step_ms(repeats: int, l_normal: float, x: torch.Tensor) -> float:
    torch.manual_seed(0)
    vae = DiffGIVAE("small").train()
    opt = torch.optim.AdamW(vae.parameters(), lr=1e-4)

    def step():
        opt.zero_grad()
        recon, post = vae(x)
        vae_loss(recon, x, post, l_normal=l_normal, render_size=128)["total"].backward()
        opt.step()

    return median_ms(step, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-sd15", action="store_true", help="leave out the slow sd15 reference")
    args = parser.parse_args()
    print(f"torch threads {torch.get_num_threads()}")
    # the training step first, so the peak memory is its own (not the sd15 decode's)
    gi = to_tensor(mesh_to_gi(skirt_mesh(), resolution=256))
    x = torch.stack([torch.rot90(gi, k, dims=(1, 2)) for k in range(4)])  # batch 4 of real geometry images
    base = _rss_mb()
    reps = max(2, args.repeats // 2)
    plain = _training_step_ms(reps, 0.0, x)
    with_normal = _training_step_ms(reps, 0.1, x)
    peak = _rss_mb()
    print(f"training step, small, batch 4 x 256^2 (random init, median of {reps}):")
    print(f"  without L_normal {plain / 1e3:6.2f} s  (reference)")
    print(f"  with L_normal    {with_normal / 1e3:6.2f} s  = {with_normal / plain:.2f}x; "
          f"peak RSS {peak:.0f} MB ({peak - base:+.0f} MB over the {base:.0f} MB before the steps)")

    z = torch.randn(1, 4, 32, 32)
    results = {}
    for layout in ("small",) + (() if args.skip_sd15 else ("sd15",)):
        vae = DiffGIVAE(layout).eval()
        with torch.no_grad():
            results[layout] = median_ms(lambda v=vae: v.decode(z), args.repeats)
    ref = results.get("sd15")
    print(f"decode 1 x 32x32x4 -> 256^2x4, median of {args.repeats}:")
    for layout, ms in results.items():
        ratio = f" = {ms / ref:.3f}x sd15" if ref else ""
        target = " (target <= 150 ms: " + ("met)" if ms <= 150 else "missed)") if layout == "small" else ""
        print(f"  {layout:6s} {ms:8.1f} ms{ratio}{target}")
    small = DiffGIVAE("small").eval()
    with torch.no_grad():
        want = small.decode(z)
        small.ae.use_subpixel_upsampling()
        fast = median_ms(lambda: small.decode(z), args.repeats)
        diff = float((small.decode(z) - want).abs().max())
    print(f"  small with sub-pixel upsampling (as the pipelines decode) {fast:8.1f} ms = "
          f"{fast / results['small']:.2f}x small; largest difference {diff:.1e}")


if __name__ == "__main__":
    main()

"""The networks of a pipeline run by ONNX Runtime on the CPU, with torch kept for training and as the fallback.

A pipeline's generator (``model(x, t, **cond) -> velocity``) and its VAE decoder (``z -> x``) are exported once
to ONNX (``torch.onnx.export``) into a cache folder keyed by the weights' SHA-256 and the torch and ONNX Runtime
versions, checked there against torch on a probe input (largest absolute difference at most :data:`TOLERANCE`),
and later loads read the checked files. Anything that fails (ONNX Runtime not installed, an export error, a
mismatch) leaves the pipeline on torch, with the reason in :attr:`Runtime.reason`. The key also covers the
source of the networks' modules, so a changed ``forward`` is exported afresh.

``$DIFFGI_RUNTIME`` chooses: ``onnx`` (the default), ``torch``. ``$DIFFGI_CACHE`` moves the cache folder
(default ``~/.cache/diffgi``).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from diffgi.atomic import atomic_path, write_text_atomic

TOLERANCE = 1e-4  # largest absolute difference to torch on the probe input (the outputs are O(1))
RUNTIMES = ("onnx", "torch")
OPSET = 17


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """torch's (and so ONNX Runtime's, :class:`OnnxModule`) intra-op threads set to ``n`` inside the block and
    restored after it; ``None`` leaves them."""
    if n is None or n == torch.get_num_threads():
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, int(n)))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def default_runtime() -> str:
    """``$DIFFGI_RUNTIME`` (``onnx`` or ``torch``), ``onnx`` when unset.

    Raises:
        ValueError: another value.
    """
    got = os.environ.get("DIFFGI_RUNTIME", "onnx").strip().lower() or "onnx"
    if got not in RUNTIMES:
        raise ValueError(f"DIFFGI_RUNTIME={got!r}: choose {' or '.join(RUNTIMES)}")
    return got


def cache_dir() -> Path:
    """Where exported networks are kept: ``$DIFFGI_CACHE/onnx`` (default ``~/.cache/diffgi/onnx``)."""
    from diffgi.paths import cache_root

    return cache_root() / "onnx"


def code_files(*modules: torch.nn.Module) -> list[Path]:
    """The source files of every module class in the networks (and of this module), sorted: what their graphs
    are traced from, so that a changed ``forward`` is exported afresh."""
    files = {Path(__file__)}
    for net in modules:
        for m in net.modules():
            source = getattr(sys.modules.get(type(m).__module__), "__file__", None)
            if source and not type(m).__module__.startswith("torch."):
                files.add(Path(source))
    return sorted(files)


def file_digest(paths: Sequence[Path]) -> str:
    """The SHA-256 (hex) of the files' bytes in order, with the torch and ONNX Runtime versions."""
    import onnxruntime

    h = hashlib.sha256(f"torch {torch.__version__} ort {onnxruntime.__version__} opset {OPSET}".encode())
    for p in paths:
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


class OnnxModule:
    """An exported network run by ONNX Runtime, called like the torch module it came from.

    It runs with as many intra-op threads as torch has at the call (``torch.get_num_threads()``), so a stage's
    thread setting holds for both runtimes; a session is made on the first call at each thread count and kept.

    Args:
        path: the ``.onnx`` file.
        inputs: the graph's input names, in the order of the positional and then keyword arguments.
    """

    def __init__(self, path: Path, inputs: Sequence[str]) -> None:
        self.path, self.inputs = Path(path), tuple(inputs)
        self._sessions: dict[int, object] = {}

    def session(self):
        """The ONNX Runtime session for torch's present thread count."""
        import onnxruntime as ort

        threads = torch.get_num_threads()
        if threads not in self._sessions:
            so = ort.SessionOptions()
            so.intra_op_num_threads, so.inter_op_num_threads = threads, 1
            so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
            so.log_severity_level = 3
            # no busy-waiting between runs: the stages after the network (and the GUI) get the cores at once
            so.add_session_config_entry("session.intra_op.allow_spinning", "0")
            self._sessions[threads] = ort.InferenceSession(str(self.path), so, providers=["CPUExecutionProvider"])
        return self._sessions[threads]

    def __call__(self, *args: torch.Tensor, **kwargs: torch.Tensor) -> torch.Tensor:
        return self.outputs(*args, **kwargs)[0]

    def outputs(self, *args: torch.Tensor, **kwargs: torch.Tensor) -> list[torch.Tensor]:
        """Every output of the graph, in its order."""
        given = list(args) + [kwargs[k] for k in self.inputs[len(args):]]
        if len(given) != len(self.inputs):
            raise ValueError(f"{self.path.name} takes {', '.join(self.inputs)}; got {len(given)} inputs")
        feed = {name: (t.float() if t.is_floating_point() else t).detach().contiguous().numpy()
                for name, t in zip(self.inputs, given, strict=True)}
        return [torch.from_numpy(a) for a in self.session().run(None, feed)]


@dataclass(frozen=True)
class Network:
    """One network to export: its file name, the module, its graph input names and a probe input for each."""

    name: str
    module: torch.nn.Module
    inputs: tuple[str, ...]
    probe: tuple[torch.Tensor, ...]


class _Decoder(torch.nn.Module):
    """``vae.decode`` as a module (what is exported)."""

    def __init__(self, vae) -> None:
        super().__init__()
        self.vae = vae

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.vae.decode(z)


class _Generator(torch.nn.Module):
    """``generator(x, t, **cond)`` with its conditions positional (what is exported)."""

    def __init__(self, generator, keys: Sequence[str]) -> None:
        super().__init__()
        self.generator, self.keys = generator, tuple(keys)

    def forward(self, x: torch.Tensor, t: torch.Tensor, *cond: torch.Tensor) -> torch.Tensor:
        return self.generator(x, t, **dict(zip(self.keys, cond, strict=True)))


def export_checked(net: Network, folder: Path) -> Path:
    """Export ``net`` to ``folder/<name>.onnx`` unless a checked export is there; returns its path.

    The export is checked against torch on ``net.probe`` before it is kept (``<name>.json`` records the largest
    difference); the files appear complete or not at all.

    Raises:
        ValueError: the exported network differs from torch by more than :data:`TOLERANCE`.
    """
    path, record = folder / f"{net.name}.onnx", folder / f"{net.name}.json"
    if path.is_file() and record.is_file():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        want = net.module(*net.probe)
        want = [want] if isinstance(want, torch.Tensor) else list(want)
        names = ["out"] + [f"out{i}" for i in range(1, len(want))]
        batch = {name: {0: "batch"} for name in (*net.inputs, *names)}
        torch.onnx.export(net.module, net.probe, str(tmp), input_names=list(net.inputs), output_names=names,
                          dynamic_axes=batch, opset_version=OPSET, dynamo=False)
        got = OnnxModule(tmp, net.inputs).outputs(*net.probe)
        # the first output to TOLERANCE; further ones (sums over many values) relative to the tensor's largest value:
        # a float sum's error scales with its terms, and a sum that nearly cancels is no more exact than its largest
        diff = max(float(np.abs(w.numpy() - g.numpy()).max() / (1.0 if k == 0 else max(1.0, float(w.abs().max()))))
                   for k, (w, g) in enumerate(zip(want, got, strict=True)))
        if not diff <= TOLERANCE:
            raise ValueError(f"{net.name}: the ONNX export differs from torch by {diff:.2e} (> {TOLERANCE:g})")
    write_text_atomic(record, json.dumps({"max_abs_diff": diff, "tolerance": TOLERANCE, "torch": torch.__version__}))
    return path


@dataclass
class Runtime:
    """What runs a pipeline's networks: ``name`` (``onnx`` or ``torch``), and why it is torch when ONNX was asked."""

    name: str
    velocity: Callable[..., torch.Tensor]
    decode: Callable[[torch.Tensor], torch.Tensor]
    reason: str = ""
    # the decode and its GroupNorm statistics (diffgi.models.region_decode.decode_recording); None: torch's
    decode_recording: Callable[[torch.Tensor], tuple] | None = None
    # the preview decoder (diffgi.models.preview_decoder): raw latent -> half-resolution positions; None: none
    decode_preview: Callable[[torch.Tensor], torch.Tensor] | None = None
    # the student's velocity (same contract as ``velocity``; training/train_student.py); None: none
    student: Callable[..., torch.Tensor] | None = None


def make_runtime(vae, generator, weights: Sequence[Path], probe_cond: dict[str, torch.Tensor],
                 latent_shape: tuple[int, int, int], want: str | None = None,
                 preview: torch.nn.Module | None = None, student: torch.nn.Module | None = None) -> Runtime:
    """The runtime for a pipeline's networks (see the module docstring).

    Args:
        vae: the pipeline's :class:`~diffgi.models.vae.DiffGIVAE` (its ``decode`` is exported).
        generator: the velocity network ``generator(x, t, **cond)``.
        weights: the weight files that the export is keyed by (both networks'), with the networks' source.
        probe_cond: a condition of batch 2 for the probe (e.g. ``{"occupancy": (2, C, R, R)}``).
        latent_shape: ``(C, h, w)`` of a latent.
        want: ``onnx`` or ``torch`` (default :func:`default_runtime`).
        preview: the pipeline's preview decoder, if it has one (exported too; its weights among ``weights``).
        student: the pipeline's one-evaluation student, if it has one (a second velocity network like
            ``generator``; exported too, its weights among ``weights``).
    """
    torch_rt = Runtime("torch", generator, vae.decode, decode_preview=preview, student=student)
    want = want or default_runtime()
    if want not in RUNTIMES:
        raise ValueError(f"runtime {want!r}: choose {' or '.join(RUNTIMES)}")
    if want == "torch":
        return torch_rt
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        torch_rt.reason = "onnxruntime is not installed"
        return torch_rt
    g = torch.Generator().manual_seed(0)
    z = torch.randn((2, *latent_shape), generator=g)
    keys = tuple(probe_cond)
    from diffgi.models import region_decode

    recording = region_decode.RecordingDecoder(vae.ae).eval()
    nets = [Network("decoder", _Decoder(vae).eval(), ("z",), (z[:1],)),
            Network("generator", _Generator(generator, keys).eval(), ("x", "t", *keys),
                    (z, torch.tensor([0.25, 0.75]), *probe_cond.values())),
            Network("decoder_recording", recording, ("z",), (z[:1],))]
    extra = [m for m in (preview, student) if m is not None]
    if preview is not None:
        nets.append(Network("decoder_preview", preview, ("z",), (z[:1],)))
    if student is not None:
        nets.append(Network("student", _Generator(student, keys).eval(), ("x", "t", *keys),
                            (torch.zeros_like(z), torch.zeros(2), *probe_cond.values())))
    try:
        folder = cache_dir() / file_digest([*weights, *code_files(vae, generator, recording, *extra)])
        dec, gen, rec, *more = (export_checked(n, folder) for n in nets)
    except Exception as exc:  # noqa: BLE001 - any failure of the export leaves the pipeline on torch
        torch_rt.reason = f"the ONNX export failed ({type(exc).__name__}: {str(exc)[:200]})"
        return torch_rt
    rec_module = OnnxModule(rec, ("z",))
    pre = OnnxModule(more.pop(0), ("z",)) if preview is not None else None
    stu = OnnxModule(more.pop(0), ("x", "t", *keys)) if student is not None else None
    return Runtime("onnx", OnnxModule(gen, ("x", "t", *keys)), OnnxModule(dec, ("z",)),
                   decode_recording=lambda raw: recording.stats_of(rec_module.outputs(raw)),
                   decode_preview=pre, student=stu)

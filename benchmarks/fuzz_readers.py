"""Fuzz every file reader: N mutations of valid files per reader, each read in a worker process capped in memory
and watched by a clock; a table per reader of inputs tried, ok, clean errors, anything else, time-outs and peak
memory.

    python benchmarks/fuzz_readers.py [--n 10000] [--readers native,dxf,...] [--timeout 10] [--memory-gb 4]

"Clean" is what the CLI and the app catch and show in one line: ValueError, FileNotFoundError, OSError. Anything
else would reach a user as a traceback; those are listed by signature (type and the innermost project frame) with
the first input that gave them (its seed, so ``--replay READER SEED`` reads it again and prints the traceback).
Accepted patterns are also checked for non-finite or absurd numbers ("accepted bad").

Mutations: JSON readers get structure-aware ones (a random node replaced by a random JSON value, a key deleted, a
node wrapped in a list, a number made huge or NaN) and byte-level ones; DXF gets (group code, value) pair
edits; OBJ token and line edits; EXR metadata edits and byte flips; pipeline folders edits of their JSON files.
"""

from __future__ import annotations

import argparse
import json
import random
import select
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
READERS = ("native", "garmentcode", "neurips21", "dxf", "exr", "obj", "dgs", "autosave", "pipeline")
CLEAN = (ValueError, FileNotFoundError, OSError)


# -- seeds ---------------------------------------------------------------------------------------------------
def _seed(reader: str, folder: Path) -> Path:
    """A valid input of ``reader`` written under ``folder``."""
    from diffgi.garment import templates

    if reader == "native":
        from diffgi.garment.io.native import save_pattern

        save_pattern(folder / "seed.json", templates.make("tee"))
        return folder / "seed.json"
    if reader == "garmentcode":
        fixture = REPO.parent / "shared" / "fixtures" / "garmentcode" / "shirt_mean_specification.json"
        shutil.copy(fixture, folder / "seed.json")
        return folder / "seed.json"
    if reader == "neurips21":
        shutil.copy(REPO / "tests" / "data" / "patterns" / "neurips21_tee_specification.json", folder / "seed.json")
        return folder / "seed.json"
    if reader == "dxf":
        from diffgi.garment.io.dxf import save_dxf

        save_dxf(folder / "seed.dxf", templates.make("shirt"))
        return folder / "seed.dxf"
    if reader == "exr":
        from diffgi import load_mesh, mesh_to_gi

        mesh_to_gi(load_mesh(REPO / "resources" / "examples" / "skirt.obj"), resolution=64).save(folder / "seed.exr")
        return folder / "seed.exr"
    if reader == "obj":
        shutil.copy(REPO / "resources" / "examples" / "skirt.obj", folder / "seed.obj")
        return folder / "seed.obj"
    if reader in ("dgs", "autosave"):
        from app.model import files
        from app.model.project import from_template, save_project

        project = from_template("shirt")
        if reader == "dgs":
            save_project(folder / "seed.dgs", project)
            return folder / "seed.dgs"
        return files.write_autosave(project, "/somewhere/shirt.dgs", path=folder / "seed.autosave")
    if reader == "pipeline":
        sys.path.insert(0, str(REPO / "tests"))
        from helpers import tiny_drape_pipeline

        tiny_drape_pipeline().save_pretrained(folder / "seed")
        return folder / "seed"
    raise ValueError(reader)


def _read(reader: str, path: Path):
    """Read ``path`` as ``reader`` does; returns what it read."""
    if reader == "native":
        from diffgi.garment.io.native import load_pattern

        return load_pattern(path)
    if reader in ("garmentcode", "neurips21"):
        from diffgi.garment.io.garmentcode import load_garmentcode

        return load_garmentcode(path)
    if reader == "dxf":
        from diffgi.garment.io.dxf import load_dxf

        return load_dxf(path)
    if reader == "exr":
        from diffgi.geometry_image import GeometryImage

        return GeometryImage.load(path)
    if reader == "obj":
        from diffgi.obj_io import read_obj

        return read_obj(path)
    if reader == "dgs":
        from app.model.project import load_project

        return load_project(path).pattern
    if reader == "autosave":
        from app.model import files

        return files.recover(path)[0].pattern
    if reader == "pipeline":
        from diffgi.pipeline import DrapePipeline

        return DrapePipeline.from_pretrained(path)
    raise ValueError(reader)


def _bad_numbers(reader: str, got) -> bool:
    """Whether an accepted result holds non-finite or absurd numbers (patterns: |x| > 1e4 cm)."""
    import numpy as np

    from diffgi.garment.pattern import Pattern

    if isinstance(got, Pattern):
        for p in got.panels:
            nums = [*np.ravel(p.vertices), *p.translation, *p.rotation]
            nums += [c for e in p.edges for pt in e.controls for c in pt] + [e.arc[0] for e in p.edges if e.arc]
            a = np.asarray(nums, dtype=np.float64)
            if not np.isfinite(a).all() or np.abs(a).max(initial=0) > 1e4:
                return True
        return any(not all(np.isfinite(r)) for s in got.seams for r in (s.range_a, s.range_b))
    if reader == "exr":
        return not (np.isfinite(got.position).all() and np.isfinite(got.tsdf).all())
    if reader == "obj":
        return not np.isfinite(got.verts_v3).all()
    return False


# -- mutations -----------------------------------------------------------------------------------------------
def _random_json(rng: random.Random, depth: int = 0):
    pick = rng.randrange(10 if depth < 3 else 7)
    if pick == 0:
        return None
    if pick == 1:
        return rng.choice([True, False])
    if pick == 2:
        return rng.choice([0, -1, 1, 3, 2**63, -(2**70), 10**100])
    if pick == 3:
        return rng.choice([float("nan"), float("inf"), -1e308, 1e-320, 0.5, -3.0, 1e9])
    if pick == 4:
        return rng.choice(["", "x", "line", "arc", "quadratic", "cubic", "circle", "front", "\u0000", "9" * 30])
    if pick == 5:
        return rng.choice([[], {}])
    if pick == 6:
        return rng.choice([[0, 0], [1e9, 1e9], [0], [[0, 0], [1, 0], [1, 1]]])
    if pick == 7:
        return [_random_json(rng, depth + 1) for _ in range(rng.randrange(4))]
    if pick == 8:
        return {rng.choice(["panels", "edges", "vertices", "name", "a", "kind"]): _random_json(rng, depth + 1)}
    return NEST


NEST = "__deeply_nested__"  # replaced in the written text by a list nested thousands deep


def _nodes(d, max_depth: int = 40):
    """``(path, node)`` of every node of a JSON tree down to ``max_depth`` (iteratively)."""
    stack = [((), d)]
    while stack:
        path, node = stack.pop()
        yield path, node
        if len(path) >= max_depth:
            continue
        if isinstance(node, dict):
            stack += [(path + (k,), v) for k, v in node.items()]
        elif isinstance(node, list):
            stack += [(path + (i,), v) for i, v in enumerate(node)]


def _dumps(d, rng: random.Random) -> str:
    """JSON text of ``d``, the first :data:`NEST` written as a list nested 1,000 to 200,000 deep."""
    text = json.dumps(d)
    n = rng.choice([1000, 5000, 200_000])
    return text.replace(f'"{NEST}"', "[" * n + "]" * n, 1)


def _mutate_json(d, rng: random.Random):
    nodes = list(_nodes(d))
    for _ in range(rng.randint(1, 3)):
        path, node = rng.choice(nodes)
        if not path:
            continue
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        op = rng.randrange(5)
        if op == 0 and isinstance(parent, dict):
            del parent[key]
        elif op == 1:
            parent[key] = [node]
        elif op == 2 and isinstance(node, (int, float)) and not isinstance(node, bool):
            parent[key] = rng.choice([node * 1e12, float("nan"), -node, 2**64, int(1e30)])
        else:
            parent[key] = _random_json(rng)
        nodes = list(_nodes(d))
    return d


def _mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        if not b:
            break
        i = rng.randrange(len(b))
        op = rng.randrange(4)
        if op == 0:
            b[i] = rng.randrange(256)
        elif op == 1:
            del b[i:i + rng.randint(1, 64)]
        elif op == 2:
            b[i:i] = rng.choice([b"9" * 40, b"nan", b"-", b"\x00", b"{", b"]", b"1e999"])
        else:
            b = b[:i]
    return bytes(b)


def _mutate_dxf(text: str, rng: random.Random) -> str:
    lines = text.split("\n")
    pairs = [lines[i:i + 2] for i in range(0, len(lines) - 1, 2)]
    for _ in range(rng.randint(1, 5)):
        i = rng.randrange(len(pairs))
        op = rng.randrange(5)
        value = rng.choice(["nan", "inf", "1e308", "-1e400", "0", "-1", "99999999999999999999", "", "LINE", "POINT",
                            "ENDBLK", "8", "10", "Quantity: 1e9", "Size: ", "Units: ENGLISH", "2", "x"])
        if op == 0:
            pairs[i][1] = value
        elif op == 1:
            pairs[i][0] = value
        elif op == 2:
            del pairs[i]
        elif op == 3:
            pairs[i:i] = [list(p) for p in pairs[i:i + 6]]
        else:
            j = rng.randrange(len(pairs))
            pairs[i], pairs[j] = pairs[j], pairs[i]
    return "\n".join(x for p in pairs for x in p)


def _mutate_obj(text: str, rng: random.Random) -> str:
    lines = text.split("\n")
    for _ in range(rng.randint(1, 5)):
        i = rng.randrange(len(lines))
        tokens = lines[i].split()
        op = rng.randrange(4)
        if op == 0 and tokens:
            tokens[rng.randrange(len(tokens))] = rng.choice(["nan", "inf", "-0", "0", "99999999999999999999999",
                                                             "-5", "1/2/3", "//", "x", "1e400"])
            lines[i] = " ".join(tokens)
        elif op == 1:
            del lines[i]
        elif op == 2:
            lines.insert(i, rng.choice(["f 1 2", "f 1 2 3 4 5 6", "v 1", "vt", "g", "f -99 1 2", "l 1"]))
        else:
            lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)]
    return "\n".join(lines)


def _make_input(reader: str, seed_path: Path, k: int, folder: Path) -> Path:
    """Mutation ``k`` of the seed, written under ``folder``."""
    rng = random.Random(f"{reader}-{k}")
    if reader == "pipeline":
        out = folder / f"p{k}"
        shutil.copytree(seed_path, out)
        jsons = sorted(out.rglob("*.json"))
        target = rng.choice(jsons)
        if rng.random() < 0.85:
            d = _mutate_json(json.loads(target.read_text()), rng)
            target.write_text(_dumps(d, rng))
        else:
            target.write_bytes(_mutate_bytes(target.read_bytes(), rng))
        return out
    data = seed_path.read_bytes()
    out = folder / f"input{seed_path.suffix}"
    structured = rng.random() < 0.8
    if reader in ("native", "garmentcode", "neurips21", "dgs", "autosave") and structured:
        d = json.loads(data)
        out.write_text(_dumps(_mutate_json(d, rng), rng))
    elif reader == "dxf" and structured:
        out.write_text(_mutate_dxf(data.decode("utf-8", errors="surrogateescape"), rng), errors="surrogateescape")
    elif reader == "obj" and structured:
        out.write_text(_mutate_obj(data.decode(), rng))
    elif reader == "exr" and structured:
        _mutate_exr(seed_path, out, rng)
    else:
        out.write_bytes(_mutate_bytes(data, rng))
    return out


def _mutate_exr(seed_path: Path, out: Path, rng: random.Random) -> None:
    import OpenImageIO as oiio

    from diffgi.geometry_image import META_ATTRIBUTE

    inp = oiio.ImageInput.open(str(seed_path))
    spec = inp.spec()
    pixels = inp.read_image(format=oiio.FLOAT)
    inp.close()
    meta = json.loads(spec.getattribute(META_ATTRIBUTE))
    spec.attribute(META_ATTRIBUTE, _dumps(_mutate_json(meta, rng), rng))
    if rng.random() < 0.2:
        spec.channelnames = tuple(rng.choice(["P.X", "tsdf", "x", "chart"]) for _ in spec.channelnames)
    o = oiio.ImageOutput.create(str(out))
    o.open(str(out), spec)
    o.write_image(pixels)
    o.close()


# -- worker and driver ---------------------------------------------------------------------------------------
def _signature(exc: BaseException) -> str:
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "/diffgi/" in f.filename or "/app/" in f.filename]
    where = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else "?"
    return f"{type(exc).__name__} at {where}"


def _drape_outcome(pattern, pipe) -> str:
    """``ok``, ``named`` (a clean error naming a panel, edge or seam), ``vague`` (a clean error that does not) or
    ``raw: TYPE`` for the shipped drape of an accepted pattern."""
    try:
        pipe(pattern, seed=0)
        return "ok"
    except CLEAN as exc:
        text = str(exc)
        names = [p.name for p in pattern.panels]
        return "named" if any(n and n in text for n in names) or any(w in text for w in ("panel", "edge", "seam")) \
            else f"vague: {text[:80]}"
    except BaseException as exc:  # noqa: BLE001
        return f"raw: {_signature(exc)}"


def worker(reader: str, first: int, last: int, memory_gb: float, drape: bool = False) -> None:
    """Read mutations ``first .. last - 1``; one JSON line each on stdout (with ``drape``: the accepted patterns'
    drape outcome too)."""
    import resource

    cap = int(memory_gb * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    pipe = None
    if drape:
        from diffgi.pipeline import DrapePipeline

        pipe = DrapePipeline.from_pretrained()
    with tempfile.TemporaryDirectory() as tmp:
        seed = _seed(reader, Path(tmp))
        for k in range(first, last):
            work = Path(tmp) / f"w{k}"
            work.mkdir()
            print(json.dumps({"k": k, "status": "start"}), flush=True)
            path = _make_input(reader, seed, k, work)
            t = time.perf_counter()
            try:
                got = _read(reader, path)
                status, sig = ("bad" if _bad_numbers(reader, got) else "ok"), ""
            except CLEAN:
                status, sig = "clean", ""
            except BaseException as exc:  # noqa: BLE001 - what the fuzzer looks for
                status, sig = "raw", _signature(exc)
            ms = (time.perf_counter() - t) * 1e3
            outcome = _drape_outcome(got, pipe) if pipe is not None and status == "ok" else ""
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(json.dumps({"k": k, "status": status, "sig": sig, "ms": ms, "rss_mb": rss, "drape": outcome}),
                  flush=True)
            shutil.rmtree(work, ignore_errors=True)


def run(reader: str, n: int, timeout: float, memory_gb: float, drape: bool = False) -> dict:
    counts: Counter = Counter()
    drapes: Counter = Counter()
    sigs: dict[str, int] = {}
    peak, k, slowest = 0.0, 0, 0.0
    while k < n:
        proc = subprocess.Popen([sys.executable, __file__, "--worker", reader, str(k), str(n), str(memory_gb),
                                 str(int(drape))],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, bufsize=1)
        current, started = None, time.monotonic()
        while True:
            ready, _, _ = select.select([proc.stdout], [], [], 1.0)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    break
                r = json.loads(line)
                if r["status"] == "start":
                    current, started = r["k"], time.monotonic()
                    continue
                counts[r["status"]] += 1
                peak, slowest = max(peak, r["rss_mb"]), max(slowest, r["ms"])
                if r["sig"]:
                    sigs.setdefault(r["sig"], r["k"])
                if r.get("drape"):
                    drapes[r["drape"].split(":")[0]] += 1
                    if r["drape"] not in ("ok", "named"):
                        sigs.setdefault(f"drape {r['drape']}", r["k"])
                k, current = r["k"] + 1, None
            elif current is not None and time.monotonic() - started > timeout:
                proc.kill()
                counts["timeout"] += 1
                sigs.setdefault("time-out", current)
                k = current + 1
                break
        proc.wait()
        if current is not None and k <= current:  # the worker died on this input
            counts["crashed"] += 1
            sigs.setdefault("worker died (memory cap?)", current)
            k = current + 1
        print(f"  {reader}: {k}/{n}", file=sys.stderr, end="\r")
    return {"counts": counts, "sigs": sigs, "peak_mb": peak, "slowest_ms": slowest, "drapes": drapes}


def replay(reader: str, k: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        seed = _seed(reader, Path(tmp))
        path = _make_input(reader, seed, k, Path(tmp))
        print(f"input {k} of {reader}: {path}")
        _read(reader, path)
        print("read without error")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        worker(argv[1], int(argv[2]), int(argv[3]), float(argv[4]), bool(int(argv[5])))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000, help="mutations per reader")
    ap.add_argument("--readers", default=",".join(READERS))
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds an input may take")
    ap.add_argument("--memory-gb", type=float, default=4.0, help="address-space cap of the worker")
    ap.add_argument("--drape", action="store_true", help="drape every accepted pattern with the shipped weights "
                    "(its outcome: ok, a clean error naming the element, or not)")
    ap.add_argument("--replay", nargs=2, metavar=("READER", "SEED"), help="read one input again, with traceback")
    args = ap.parse_args(argv)
    if args.replay:
        replay(args.replay[0], int(args.replay[1]))
        return 0
    readers = [r for r in args.readers.split(",") if r]
    rows = []
    for reader in readers:
        t = time.perf_counter()
        rows.append((reader, run(reader, args.n, args.timeout, args.memory_gb, args.drape), time.perf_counter() - t))
    print("\n| reader | inputs | ok | clean | accepted bad | anything else | time-outs | died | peak MB | slowest ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for reader, r, _ in rows:
        c = r["counts"]
        print(f"| {reader} | {sum(c.values())} | {c['ok']} | {c['clean']} | {c['bad']} | {c['raw']} | {c['timeout']} | "
              f"{c['crashed']} | {r['peak_mb']:.0f} | {r['slowest_ms']:.0f} |")
    if args.drape:
        print("\n| reader | accepted patterns draped | drape ok | clean error naming the element | vague error | raw |")
        print("|---|---|---|---|---|---|")
        for reader, r, _ in rows:
            d = r["drapes"]
            print(f"| {reader} | {sum(d.values())} | {d['ok']} | {d['named']} | {d['vague']} | {d['raw']} |")
    for reader, r, secs in rows:
        print(f"\n{reader} ({secs:.0f} s):" + ("" if r["sigs"] else " no raw exception"))
        for sig, k in sorted(r["sigs"].items()):
            print(f"  {sig}   (first: --replay {reader} {k})")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    raise SystemExit(main())

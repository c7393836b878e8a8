"""The drape set kept in the repository: what is expensive to remake (the physics) in a few MB, from which a fresh
clone rebuilds its dataset (patterns, drape OBJs, geometry images) in minutes.

    python -m training.drape_store pack data/designs data/drapes        (after make_dataset; resumable)
    python -m training.drape_store unpack data/drapes data/designs --workers 2   (on a fresh clone)
    python -m training.drape_store table data/drapes                    (families: made, kept, seconds)

A store is a folder of shards ``shard-NNNN.npz`` (garments ``NNNN*100`` to ``NNNN*100+99`` of the dataset, those
that were kept) and the dataset's ``manifest.json`` (every garment, the rejected ones with their reason). Per
garment a shard holds its native pattern JSON (with its arrangement), the drape's vertex positions as ``uint16``
over the garment's bounding box (0.03 mm steps on a 2 m garment) and the hash of the cloth mesh they belong to.
Triangles and UVs are not kept: :func:`diffgi.garment.drape.cloth_mesh` makes them again from the pattern, and
unpacking refuses a garment whose mesh no longer hashes the same (a changed triangulation), naming it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from diffgi.atomic import atomic_path, write_text_atomic

SHARD = 100
LEVELS = 65535


class StoreError(ValueError):
    """A store that cannot be read or does not match the code that rebuilds it."""


def quantise(verts_v3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q uint16 (V, 3), lo (3,), step (3,))`` with ``verts ~ lo + q * step`` (float32 metres)."""
    v = np.asarray(verts_v3, np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    step = np.maximum(hi - lo, 1e-9) / LEVELS
    q = np.rint((v - lo) / step).astype(np.uint16)
    return q, lo.astype(np.float64), step.astype(np.float64)


def dequantise(q: np.ndarray, lo: np.ndarray, step: np.ndarray) -> np.ndarray:
    return lo + q.astype(np.float64) * step


def _shard_path(store: Path, k: int) -> Path:
    return store / f"shard-{k:04d}.npz"


def _read_shard(path: Path) -> dict[int, dict]:
    """``{index: {"pattern", "q", "lo", "step", "digest"}}`` of a shard file."""
    try:
        with np.load(path, allow_pickle=False) as z:
            index, count = z["index"], z["count"]
            start = np.concatenate([[0], np.cumsum(count)])
            out = {}
            for j, g in enumerate(index.tolist()):
                out[int(g)] = {"pattern": str(z["pattern"][j]), "q": z["verts"][start[j]:start[j + 1]],
                               "lo": z["lo"][j], "step": z["step"][j], "digest": str(z["digest"][j])}
            return out
    except (OSError, KeyError, ValueError) as exc:
        raise StoreError(f"{path}: not a drape shard ({exc})") from None


def _write_shard(path: Path, garments: dict[int, dict]) -> None:
    keys = sorted(garments)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(
            fh, index=np.array(keys, np.int64), count=np.array([len(garments[k]["q"]) for k in keys], np.int64),
            verts=np.concatenate([garments[k]["q"] for k in keys]) if keys else np.zeros((0, 3), np.uint16),
            lo=np.array([garments[k]["lo"] for k in keys]), step=np.array([garments[k]["step"] for k in keys]),
            pattern=np.array([garments[k]["pattern"] for k in keys]), digest=np.array([garments[k]["digest"]
                                                                                      for k in keys]))


def pack(data: Path, store: Path) -> dict:
    """Add the kept garments of the dataset ``data`` (``make_dataset``'s folder) to ``store``; returns counts.

    A shard is rewritten only when it gains garments, so packing again after a longer run adds what is new.
    """
    from tqdm import tqdm

    from training.make_dataset import dataset_manifest

    try:
        manifest = dataset_manifest(data)
    except FileNotFoundError as exc:
        raise StoreError(str(exc)) from None
    store.mkdir(parents=True, exist_ok=True)
    done = [g for g in manifest["garments"] if g["status"] == "done"]
    by_shard: dict[int, list[dict]] = defaultdict(list)
    for g in done:
        by_shard[g["index"] // SHARD].append(g)
    added = 0
    for k, entries in tqdm(sorted(by_shard.items()), desc="shards", unit="shard"):
        path = _shard_path(store, k)
        have = _read_shard(path) if path.is_file() else {}
        new = [g for g in entries if g["index"] not in have]
        for g in new:
            folder = data / "garments" / f"g{g['index']:06d}"
            cloth = np.load(folder / "cloth.npz", allow_pickle=False)
            q, lo, step = quantise(cloth["verts"])
            have[g["index"]] = {"pattern": (folder / "pattern.json").read_text(), "q": q, "lo": lo, "step": step,
                                "digest": str(cloth["faces_digest"])}
        if new:
            _write_shard(path, have)
            added += len(new)
    merged = _merged_manifest(store, manifest)
    write_text_atomic(store / "manifest.json", json.dumps(merged, indent=1) + "\n")
    return {"added": added, "kept": sum(g["status"] == "done" for g in merged["garments"]),
            "garments": len(merged["garments"]), "bytes": store_bytes(store)}


def _merged_manifest(store: Path, manifest: dict) -> dict:
    """The store's manifest grown by a dataset's: entries by index, the newer run's where both have one."""
    from training.family_ranges import family_ranges

    path = store / "manifest.json"
    old = json.loads(path.read_text()) if path.is_file() else {"garments": []}
    for key in ("sampler", "coarse", "seed"):
        if key in old and key in manifest and old[key] != manifest[key]:
            raise StoreError(f"{store} holds a dataset with {key} {old[key]!r}, this one has {manifest[key]!r}")
    if "n" in old:  # the dataset's family ranges grow the store's: the same families for every index both have
        have, new = family_ranges(old), family_ranges(manifest)
        if len(new) < len(have) or any((a["start"], a["families"]) != (b["start"], b["families"])
                                       for a, b in zip(have, new, strict=False)):
            raise StoreError(f"{store} holds a dataset whose garments are drawn from the families {have}; this one "
                             f"draws them from {new}")
    entries = {g["index"]: g for g in old["garments"]}
    entries.update({g["index"]: g for g in manifest["garments"]})
    head = {k: v for k, v in manifest.items() if k not in ("garments", "counts", "shard")}
    return {**head, "garments": [entries[k] for k in sorted(entries)]}


def store_bytes(store: Path) -> int:
    """Bytes the store takes on disk."""
    return sum(p.stat().st_size for p in store.glob("*") if p.is_file())


def _unpack_shard(job: tuple[str, str, bool, int]) -> int:
    """Rebuild the garments of one shard (in a worker process); returns how many were made."""
    from diffgi.garment.drape import DrapeResult, cloth_mesh
    from diffgi.garment.drape_gi import drape_to_gi
    from diffgi.garment.io.native import pattern_from_dict
    from diffgi.obj_io import write_obj
    from training.make_dataset import FILES, drape_settings, faces_digest, save_cloth

    path, out, coarse, resolution = Path(job[0]), Path(job[1]), job[2], job[3]
    settings = drape_settings(coarse)
    made = 0
    for index, g in _read_shard(path).items():
        folder = out / "garments" / f"g{index:06d}"
        if all((folder / f).is_file() for f in FILES):
            continue
        pattern = pattern_from_dict(json.loads(g["pattern"]), f"garment {index}", validate=False)
        cm = cloth_mesh(pattern, settings)
        if faces_digest(cm.faces_f3) != g["digest"] or len(cm.xyz_v3) != len(g["q"]):
            raise StoreError(f"garment {index} ({path.name}): the cloth mesh made from its pattern is not the one "
                             "it was draped as (the triangulation changed); drape it again with make_dataset")
        verts = dequantise(g["q"], g["lo"], g["step"])
        mesh = DrapeResult(verts, cm.faces_f3, cm.uv_v2, cm.panel_v, pattern.panel_names, cm.seam_pairs).to_uvmesh()
        folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(folder / "pattern.json", g["pattern"])
        write_obj(folder / "drape.obj", mesh)
        save_cloth(folder / "cloth.npz", verts, cm.faces_f3)
        drape_to_gi(mesh, pattern, resolution).save(folder / "gi.exr")  # last: it marks the garment done
        made += 1
    return made


def unpack(store: Path, out: Path, resolution: int = 256, workers: int = 1) -> dict:
    """Rebuild ``out`` (``make_dataset``'s layout: ``pattern.json``, ``drape.obj``, ``cloth.npz``, ``gi.exr`` per
    kept garment, and ``manifest.json``) from ``store``, a shard per process; garments already complete in ``out``
    are skipped.

    Raises:
        StoreError: no store here, or a garment whose cloth mesh the code no longer makes the same.
    """
    import multiprocessing as mp

    from tqdm import tqdm

    manifest_path = store / "manifest.json"
    if not manifest_path.is_file():
        raise StoreError(f"{store}: no manifest.json (not a drape store)")
    manifest = json.loads(manifest_path.read_text())
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(p), str(out), bool(manifest.get("coarse", False)), resolution)
            for p in sorted(store.glob("shard-*.npz"))]
    t0, made = time.perf_counter(), 0
    bar = tqdm(total=len(jobs), desc="shards", unit="shard")
    if workers <= 1:
        for job in jobs:
            made += _unpack_shard(job)
            bar.update(1)
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for n in pool.imap_unordered(_unpack_shard, jobs):
                made += n
                bar.update(1)
    bar.close()
    write_text_atomic(out / "manifest.json", json.dumps({**manifest, "resolution": resolution}, indent=1) + "\n")
    return {"made": made, "seconds": time.perf_counter() - t0}


def family_table(store: Path) -> list[dict]:
    """Per family: samples made, kept, the reasons for rejection, seconds per kept garment (mean)."""
    manifest = json.loads((store / "manifest.json").read_text())
    rows: dict[str, dict] = {}
    for g in manifest["garments"]:
        r = rows.setdefault(g["family"], {"family": g["family"], "made": 0, "kept": 0, "seconds": [],
                                           "reasons": Counter()})
        r["made"] += 1
        if g["status"] == "done":
            r["kept"] += 1
            if "seconds" in g:
                r["seconds"].append(g["seconds"])
        else:
            reason = g.get("error", "")
            r["reasons"][reason.split(":")[1].strip().split(" (")[0] if "implausible" in reason else reason[:40]] += 1
    for r in rows.values():
        r["seconds"] = float(np.mean(r["seconds"])) if r["seconds"] else float("nan")
    return [rows[k] for k in sorted(rows)]


def main(argv: list[str] | None = None) -> int:
    """``pack``, ``unpack`` or ``table``; returns the exit code."""
    parser = argparse.ArgumentParser(prog="drape_store", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("pack", help="add a dataset's kept drapes to a store")
    p.add_argument("data", type=Path)
    p.add_argument("store", type=Path)
    u = sub.add_parser("unpack", help="rebuild a dataset from a store")
    u.add_argument("store", type=Path)
    u.add_argument("out", type=Path)
    u.add_argument("--resolution", type=int, default=256)
    u.add_argument("--workers", type=int, default=1, help="processes (a shard each)")
    t = sub.add_parser("table", help="families: made, kept, seconds")
    t.add_argument("store", type=Path)
    args = parser.parse_args(argv)
    try:
        if args.cmd == "pack":
            r = pack(args.data, args.store)
            print(f"added {r['added']}; the store keeps {r['kept']} of {r['garments']} garments in "
                  f"{r['bytes'] / 1e6:.1f} MB -> {args.store}")
        elif args.cmd == "unpack":
            r = unpack(args.store, args.out, args.resolution, args.workers)
            print(f"rebuilt {r['made']} garments in {r['seconds']:.0f} s -> {args.out}")
        else:
            print("| family | made | kept | kept share | s per garment | rejected because |")
            print("|---|---|---|---|---|---|")
            for r in family_table(args.store):
                why = ", ".join(f"{n}x {k}" for k, n in r["reasons"].most_common(3)) or "-"
                print(f"| {r['family']} | {r['made']} | {r['kept']} | {r['kept'] / max(r['made'], 1):.0%} | "
                      f"{r['seconds']:.1f} | {why} |")
    except (StoreError, OSError) as exc:
        print(f"drape_store: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Make a dataset of draped garments: sampled patterns -> Newton drapes -> geometry images.

    python -m training.make_dataset --n 500 --out data/synthetic --seed 0 --workers 2
    python -m training.make_dataset --n 500 --out data/synthetic --shard 1/4     (one of four machines)
    python -m training.make_dataset --from-meshes my_garmageset/ --out data/garmageset

Per garment ``g`` (seeded by ``seed`` and ``g``, so any garment can be made
again alone) a design is sampled from the design space
(:mod:`diffgi.garment.designs`; ``--families`` restricts it, ``--sampler
templates`` draws the five templates instead; a set grows by index ranges,
each with its families, see :mod:`training.family_ranges`), auto-arranged on the realistic
mannequin of its body (:mod:`diffgi.garment.arrange`) and draped there by
Newton; the folder ``OUT/garments/gNNNNNN/`` gets ``pattern.json`` (the native
pattern, with its arrangement), ``drape.obj`` (``vt`` = pattern cm, one ``g``
per panel), ``cloth.npz`` (the drape's vertex positions in cloth-mesh order,
what :mod:`training.drape_store` keeps) and ``gi.exr`` (256^2 geometry image
whose TSDF is the pattern's own). Every file is written atomically and a
garment counts as done once all four exist, so an interrupted run resumes
where it stopped. Drapes that fail (blow-up,
fallen off the body) or that the plausibility report rejects
(:mod:`diffgi.garment.quality`: crushed or stretched panels, sharp folds,
cloth inside the body) are recorded with the reason and leave no files. Each shard keeps
``manifest-I-of-N.json``; ``manifest.json`` merges those present, with the
split of every garment (train/val/test, 90/5/5 by its seed), its design
parameters and its tags (``hood``, ``godet``, ``jumpsuit``, ...: what a
held-out-family split leaves out of training).

``--from-meshes`` instead converts a user's garments, GarmageSet-style OBJs
(``v``/``vt``/``g`` per panel, ``l i j`` stitch lines) or ABO GLBs, into the
same layout (``gi.exr`` per mesh).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
import warnings
import zlib
from pathlib import Path

import numpy as np

from diffgi.atomic import write_text_atomic
from training.family_ranges import FIRST_FAMILIES, families_of, grown_ranges

FILES = ("pattern.json", "drape.obj", "cloth.npz", "gi.exr")
SAMPLERS = ("designs", "templates")
SPLITS = (("train", 0.90), ("val", 0.95), ("test", 1.0))


def garment_seed(seed: int, index: int) -> int:
    """The seed of garment ``index`` of a dataset made with ``seed``."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def split_of(gseed: int) -> str:
    """The split of a garment, from its seed (90/5/5)."""
    u = np.random.default_rng([gseed, 7]).random()
    return next(name for name, upper in SPLITS if u < upper)


def drape_settings(coarse: bool):
    """The :class:`~diffgi.garment.drape.DrapeSettings` a dataset's drapes use (``coarse``: its manifest's flag)."""
    from diffgi.garment.drape import DrapeSettings

    return DrapeSettings(max_area_cm2=15.0, spacing_cm=4.0, settle_frames=60) if coarse else DrapeSettings()


def sampled_garment(gseed: int, sampler: str = "templates", families: tuple[str, ...] = ()):
    """``(family, body, design, pattern)`` of the garment of seed ``gseed``, its pattern auto-arranged on the
    realistic mannequin of its body (what the dataset drapes).

    Args:
        gseed: the garment's seed.
        sampler: ``"designs"`` (:func:`diffgi.garment.designs.sample`; ``design`` is its parameters, a dict) or
            ``"templates"`` (the five templates; ``design`` a :class:`~diffgi.garment.templates.Design`), as the
            dataset's manifest says (``templates`` for manifests from before the design space).
        families: the design families to draw from (:data:`FIRST_FAMILIES` when empty); a dataset's are those of
            the range its garment's index lies in (:func:`families_of`).
    """
    from diffgi.garment.arrange.auto import auto_arrange

    if sampler == "templates":
        from diffgi.garment import templates

        family, body, design, pattern = templates.sample(seed=gseed)
    elif sampler == "designs":
        from diffgi.garment import designs

        fams = families or FIRST_FAMILIES
        pick = fams[int(np.random.default_rng([gseed, 5]).integers(len(fams)))]
        smp = designs.sample(pick, gseed)
        family, body, design, pattern = smp.family, smp.body, smp.params(), smp.pattern
    else:
        raise ValueError(f"unknown sampler {sampler!r}; choose one of {', '.join(SAMPLERS)}")
    return family, body, design, auto_arrange(pattern, body, reset=True).pattern


def design_tags(family: str, design) -> list[str]:
    """What a held-out split can leave out of training: the family and the distinctive parts of a design
    (``hood``, ``collar``, a skirt's kind, ``sleeveless``, ``open_front``, ``cuffs`` on the sleeves,
    ``flared`` or ``cuffed`` trousers)."""
    tags = [family]
    parts = design.get("parts", {}) if isinstance(design, dict) else {}
    if "hood" in parts:
        tags.append("hood")
    if "collar" in parts:
        tags.append("collar")
    if "skirt" in parts:
        tags.append(parts["skirt"]["kind"])
    if parts.get("sleeves", {}).get("kind") == "none":
        tags.append("sleeveless")
    if parts.get("sleeves", {}).get("cuff", 0.0) > 0:
        tags.append("cuffs")
    if parts.get("bodice", {}).get("front") == "opening":
        tags.append("open_front")
    if parts.get("trousers", {}).get("fit") == "flared":
        tags.append("flared")
    if parts.get("trousers", {}).get("cuff", 0.0) > 0:
        tags.append("cuffed")
    return tags


def _make_one(job: tuple[int, int, str, bool, int, str, tuple[str, ...], dict | None]) -> dict:
    """Make garment ``index`` (in a worker process); returns its manifest entry. ``failed``, an earlier run's entry
    for it that failed, is returned again when its seed still makes the same design (the drape would fail again)."""
    index, seed, out, coarse, resolution, sampler, families, failed = job
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import DrapeError, drape
    from diffgi.garment.drape_gi import drape_to_gi
    from diffgi.garment.io.native import save_pattern
    from diffgi.garment.quality import plausibility
    from diffgi.obj_io import write_obj

    gseed = garment_seed(seed, index)
    folder = Path(out) / "garments" / f"g{index:06d}"
    entry = {"index": index, "seed": gseed, "split": split_of(gseed)}
    family, body, design, pattern = sampled_garment(gseed, sampler, families)
    entry["family"] = family
    if isinstance(design, dict):
        entry.update(design=design, tags=design_tags(family, design))
        if failed is not None and json.loads(json.dumps(design)) == failed.get("design") \
                and failed.get("seed") == gseed:
            return failed
    if all((folder / f).is_file() for f in FILES):
        entry["status"] = "done"
        return entry
    settings = drape_settings(coarse)
    t0 = time.perf_counter()
    mannequin_mesh = mannequin(body)
    try:
        result = drape(pattern, mannequin_mesh, settings)
    except DrapeError as exc:
        entry.update(status="failed", error=str(exc))
        return entry
    mesh = result.to_uvmesh()
    report = plausibility(mesh, mannequin_mesh, result.seam_gap)
    if not report.plausible:
        entry.update(status="failed", error="implausible drape: " + "; ".join(report.problems))
        return entry
    gi = drape_to_gi(mesh, pattern, resolution)
    folder.mkdir(parents=True, exist_ok=True)
    save_pattern(folder / "pattern.json", pattern)
    write_obj(folder / "drape.obj", mesh)
    save_cloth(folder / "cloth.npz", result.verts_v3, result.faces_f3)
    gi.save(folder / "gi.exr")  # last: its presence marks the garment done
    entry.update(status="done", seconds=round(time.perf_counter() - t0, 2), particles=result.stats["particles"],
                 frames=result.stats["frames"], settled=result.stats["settled"],
                 seam_gap_mm=round(float(result.seam_gap.mean() * 1000), 2), pushed_out=result.stats["pushed_out"])
    return entry


def faces_digest(faces_f3: np.ndarray) -> str:
    """A short hash of a cloth mesh's triangles: a kept drape is only valid on the very mesh it was draped as."""
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(faces_f3, dtype=np.int32).tobytes()).hexdigest()[:16]


def save_cloth(path: Path, verts_v3: np.ndarray, faces_f3: np.ndarray) -> None:
    """Write a drape's ``(V, 3)`` positions (m, cloth-mesh order) and its mesh's :func:`faces_digest`,
    atomically."""
    from diffgi.atomic import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, verts=np.asarray(verts_v3, np.float32), faces_digest=np.array(faces_digest(faces_f3)))


def _parse_shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard {text!r}: give I/N, e.g. 0/4") from None
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard {text!r}: I must be in 0..N-1")
    return i, n


def merge_manifests(out: Path) -> dict:
    """Merge the shard manifests under ``out`` into ``manifest.json``; returns it."""
    garments: dict[int, dict] = {}
    meta = {}
    for path in sorted(out.glob("manifest-*-of-*.json")):
        part = json.loads(path.read_text())
        meta = {k: v for k, v in part.items() if k != "garments"}
        for g in part["garments"]:
            garments[g["index"]] = g
    merged = {**meta, "shard": None, "garments": [garments[k] for k in sorted(garments)]}
    merged["counts"] = {s: sum(1 for g in merged["garments"] if g["split"] == s and g["status"] == "done")
                        for s, _ in SPLITS}
    write_text_atomic(out / "manifest.json", json.dumps(merged, indent=1) + "\n")
    return merged


def dataset_manifest(out: Path) -> dict:
    """The manifest of the dataset under ``out`` as it stands, also while a run is making it: ``manifest.json``
    grown by the shard manifests (fresher during a run), entries by garment index.

    Raises:
        FileNotFoundError: no manifest under ``out``.
    """
    paths = [out / "manifest.json"] if (out / "manifest.json").is_file() else []
    paths += sorted(out.glob("manifest-*-of-*.json"))
    if not paths:
        raise FileNotFoundError(f"{out}: no manifest.json (make the dataset with training.make_dataset first)")
    head: dict = {}
    garments: dict[int, dict] = {}
    for path in paths:
        part = json.loads(path.read_text())
        head = {k: v for k, v in part.items() if k not in ("garments", "counts", "shard")}
        garments.update({g["index"]: g for g in part.get("garments", [])})
    return {**head, "garments": [garments[k] for k in sorted(garments)]}


def _earlier_entries(out: Path) -> tuple[dict[int, dict], dict[int, dict]]:
    """``(done, failed)``: the entries of the manifests already under ``out`` that finished (with their timings)
    and that were rejected, by garment index."""
    done: dict[int, dict] = {}
    failed: dict[int, dict] = {}
    for path in sorted(out.glob("manifest*.json")):
        for g in json.loads(path.read_text()).get("garments", []):
            if g.get("status") == "done" and "seconds" in g:
                done[g["index"]] = g
            elif g.get("status") == "failed":
                failed[g["index"]] = g
    return done, failed


def generate(n: int, out: Path, seed: int = 0, workers: int = 1, shard: tuple[int, int] = (0, 1),
             coarse: bool = False, resolution: int = 256, sampler: str = "designs",
             families: tuple[str, ...] = (), retry_failed: bool = False) -> dict:
    """Make (or resume) this shard's garments; returns the merged manifest.

    A garment an earlier run rejected is draped again only when its seed now makes another design, or with
    ``retry_failed`` (after a change to the physics).

    ``families`` (all when empty) are those the garments beyond the dataset already under ``out`` are drawn from
    (a new range, :mod:`training.family_ranges`); the garments it has keep theirs.

    Raises:
        ValueError: a sampler other than that of the dataset already under ``out``, or other families for garments
            it has ranges for.
    """
    from tqdm import tqdm

    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}; choose one of {', '.join(SAMPLERS)}")
    every: tuple[str, ...] = ()
    if sampler == "designs":
        from diffgi.garment.designs import FAMILIES

        unknown = [f for f in families if f not in FAMILIES]
        if unknown:
            raise ValueError(f"unknown design famil{'ies' if len(unknown) > 1 else 'y'} {', '.join(unknown)}; "
                             f"choose from {', '.join(FAMILIES)}")
        every = FAMILIES
    elif families:
        raise ValueError("--families is for the design space (--sampler designs)")
    out.mkdir(parents=True, exist_ok=True)
    old = out / "manifest.json"
    was = json.loads(old.read_text()) if old.is_file() else None
    if was is not None and was.get("sampler", "templates") != sampler:
        raise ValueError(f"{out} holds a dataset sampled with --sampler {was.get('sampler', 'templates')}; grow it "
                         "with the same, or choose another --out")
    if was is not None and bool(was.get("coarse", False)) != coarse:
        raise ValueError(f"{out} holds a dataset of {'coarse' if was.get('coarse') else 'full'} cloth; grow it "
                         f"{'with' if was.get('coarse') else 'without'} --coarse, or choose another --out")
    ranges = grown_ranges(was, n, tuple(families), every)
    i, k = shard
    made, failed = _earlier_entries(out)
    if retry_failed:
        failed = {}
    jobs = [(g, seed, str(out), coarse, resolution, sampler, families_of(ranges, g), failed.get(g))
            for g in range(n) if g % k == i]
    manifest_path = out / f"manifest-{i}-of-{k}.json"
    entries: list[dict] = []
    header = {"seed": seed, "n": max(n, ranges[-1]["stop"]), "shard": [i, k], "coarse": coarse,
              "resolution": resolution, "sampler": sampler, "ranges": ranges}

    def save():
        write_text_atomic(manifest_path, json.dumps({**header, "garments": sorted(entries, key=lambda e: e["index"])},
                                                    indent=1) + "\n")

    bar = tqdm(total=len(jobs), desc=f"drapes (shard {i}/{k})", unit="garment")
    # garments finished by an earlier run keep its entry: no need to sample and arrange them again
    finished = {j[0] for j in jobs if j[0] in made and made[j[0]].get("seed") == garment_seed(seed, j[0])
                and all((out / "garments" / f"g{j[0]:06d}" / f).is_file() for f in FILES)}
    entries += [made[g] for g in sorted(finished)]
    bar.update(len(finished))
    jobs = [j for j in jobs if j[0] not in finished]
    if workers <= 1:
        results = map(_make_one, jobs)
    else:
        pool = mp.get_context("spawn").Pool(workers)
        results = pool.imap_unordered(_make_one, jobs)
    try:
        for entry in results:
            earlier = made.get(entry["index"], {})
            if entry["status"] == "done" and "seconds" not in entry and earlier.get("seed") == entry["seed"]:
                # skipped: keep what the run that made it recorded (its timings, and the design it draped, should
                # the design space have changed since)
                entry = {**entry, **earlier}
            entries.append(entry)
            if entry["status"] == "failed":
                tqdm.write(f"make_dataset: garment {entry['index']} ({entry['family']}) failed: {entry['error']}",
                           file=sys.stderr)
            save()
            bar.update(1)
    finally:
        bar.close()
        if workers > 1:
            pool.close()
            pool.join()
    save()
    return merge_manifests(out)


def from_meshes(src: Path, out: Path, resolution: int = 256) -> dict:
    """Convert a user's garment meshes (OBJ with groups and ``l`` stitches, GLB, ...) into geometry images."""
    from tqdm import tqdm

    from diffgi.convert import find_meshes, mesh_to_gi
    from diffgi.obj_io import load_mesh

    files = find_meshes(src)
    if not files:
        raise ValueError(f"{src}: no meshes (OBJ, GLB, PLY, ...) in this folder")
    entries = []
    for path in tqdm(files, desc="meshes", unit="mesh"):
        rel = path.relative_to(src).with_suffix("")
        entry = {"source": str(rel)}
        try:
            mesh = load_mesh(path)
            gi = mesh_to_gi(mesh, resolution=resolution, source=path.name, seams=_stitch_seams(mesh))
        except (ValueError, FileNotFoundError) as exc:
            entry.update(status="failed", error=str(exc))
            tqdm.write(f"make_dataset: {exc}", file=sys.stderr)
            entries.append(entry)
            continue
        folder = out / "garments" / rel
        folder.mkdir(parents=True, exist_ok=True)
        gi.save(folder / "gi.exr")
        entry.update(status="done", charts=len(gi.meta.charts), split=split_of(zlib.crc32(str(rel).encode())))
        entries.append(entry)
    manifest = {"source": str(src), "resolution": resolution, "garments": entries}
    write_text_atomic(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")
    return manifest


def _stitch_seams(mesh) -> tuple[dict, ...]:
    """Seams from OBJ ``l i j`` stitch lines: one entry per pair of groups, with its number of stitches."""
    if mesh.lines_e2 is None or len(mesh.lines_e2) == 0:
        return ()
    owner = np.full(len(mesh.verts_v3), -1)
    owner[mesh.faces_f3.ravel()] = np.repeat(mesh.face_groups_f, 3)
    a, b = owner[mesh.lines_e2[:, 0]], owner[mesh.lines_e2[:, 1]]
    pairs, counts = np.unique(np.sort(np.stack([a, b], 1), axis=1), axis=0, return_counts=True)
    return tuple({"a": [mesh.group_names[p] if p >= 0 else None], "b": [mesh.group_names[q] if q >= 0 else None],
                  "stitches": int(c)} for (p, q), c in zip(pairs, counts, strict=True))


def main(argv: list[str] | None = None) -> int:
    """Run the generator; returns the exit code."""
    parser = argparse.ArgumentParser(prog="make_dataset", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100, help="number of garments in the whole dataset")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="drape processes on this machine")
    parser.add_argument("--shard", type=_parse_shard, default=(0, 1), help="I/N: this machine's share")
    parser.add_argument("--coarse", action="store_true", help="coarse cloth meshes (fast, for tests)")
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--sampler", choices=SAMPLERS, default="designs",
                        help="the design space (default) or the five templates")
    parser.add_argument("--families", default="", help="comma-separated design families (default: all)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="drape rejected garments again even if their design is unchanged (after a physics fix)")
    parser.add_argument("--from-meshes", type=Path, help="convert a folder of garment meshes instead")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", UserWarning)
    try:
        if args.from_meshes is not None:
            m = from_meshes(args.from_meshes, args.out, args.resolution)
            done = sum(g["status"] == "done" for g in m["garments"])
            print(f"converted {done} of {len(m['garments'])} meshes into {args.out}")
            return 0 if done == len(m["garments"]) else 2
        if args.n < 1:
            raise ValueError("--n must be at least 1")
        families = tuple(f for f in args.families.split(",") if f)
        m = generate(args.n, args.out, args.seed, args.workers, args.shard, args.coarse, args.resolution,
                     args.sampler, families, args.retry_failed)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"make_dataset: error: {exc}", file=sys.stderr)
        return 2
    failed = sum(g["status"] == "failed" for g in m["garments"])
    print(f"{len(m['garments'])} garments in the manifest ({m['counts']}), {failed} failed -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

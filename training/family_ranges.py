"""A dataset's index ranges and the design families each is drawn from: how a kept set grows by new families
while every garment it has stays what it was (:mod:`training.make_dataset`)."""

from __future__ import annotations

# the design space's families when a manifest recorded no ranges ("families": [] then meant these)
FIRST_FAMILIES = ("top", "hoodie", "dress", "skirt", "trousers", "jumpsuit")


def family_ranges(manifest: dict) -> list[dict]:
    """The index ranges of a dataset and the families each is drawn from: ``[{"start", "stop", "families"}]``.

    A dataset grows by ranges: garments ``start`` to ``stop - 1`` pick their family (by seed) among that range's
    ``families``, so that adding families to a set (``--n`` beyond the last range with other ``--families``) leaves
    every earlier garment what it was. Manifests from before ranges hold one range over all ``n`` garments.
    """
    if "ranges" in manifest:
        return [dict(r) for r in manifest["ranges"]]
    fams = list(manifest.get("families", ()))
    if not fams and manifest.get("sampler", "templates") == "designs":
        fams = list(FIRST_FAMILIES)
    return [{"start": 0, "stop": int(manifest["n"]), "families": fams}]


def families_of(ranges: list[dict], index: int) -> tuple[str, ...]:
    """The families garment ``index`` is drawn from (the last range's beyond them all)."""
    return tuple(next((r for r in ranges if r["start"] <= index < r["stop"]), ranges[-1])["families"])


def grown_ranges(was: dict | None, n: int, families: tuple[str, ...], every: tuple[str, ...]) -> list[dict]:
    """The ranges after a run asking for ``n`` garments of ``families`` (``()``: as the dataset has them, or
    ``every`` beyond its end)."""
    if was is None:
        return [{"start": 0, "stop": n, "families": list(families or every)}]
    ranges = family_ranges(was)
    last = ranges[-1]
    if n <= last["stop"]:
        if families and set(families) != set(families_of(ranges, n - 1)):
            drawn = "; ".join(f"{r['start']}-{r['stop'] - 1}: {','.join(r['families']) or '(all)'}" for r in ranges)
            raise ValueError(f"its garments are drawn from these families ({drawn}); to add families, ask for more "
                             f"garments than {last['stop']} (--n) with the new --families")
        return ranges
    wanted = list(families or every)
    if wanted == list(last["families"]):
        last["stop"] = n
    else:
        ranges.append({"start": last["stop"], "stop": n, "families": wanted})
    return ranges

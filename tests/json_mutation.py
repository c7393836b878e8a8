"""Structure-aware mutations of JSON documents for the readers' property tests (Hypothesis): random nodes of a
valid document replaced, deleted, wrapped in a list, or their numbers made huge, negative, NaN or infinite."""

from __future__ import annotations

import random

from hypothesis import strategies as st

SPECIAL = st.sampled_from([float("nan"), float("inf"), -float("inf"), 2**64, -(2**63) - 1, 10**400, 1e9, -1e12])


def mutation_ops(keys: list[str], leaves: st.SearchStrategy) -> st.SearchStrategy:
    """1 or 2 ``(op, value)`` pairs for :func:`mutate_json`: values are JSON trees of ``leaves`` under objects
    keyed by ``keys`` (or short random text)."""
    tree = SPECIAL | st.recursive(leaves, lambda c: st.lists(c, max_size=4) | st.dictionaries(
        st.sampled_from(keys) | st.text(max_size=4), c, max_size=4), max_leaves=12)
    return st.lists(st.tuples(st.sampled_from(["replace", "delete", "wrap", "number", "number"]), tree), min_size=1,
                    max_size=2)


def nodes(d, path=()):
    """``(path, value)`` of every node of a JSON tree, the root first, depth first."""
    yield path, d
    if isinstance(d, dict):
        for k, v in d.items():
            yield from nodes(v, (*path, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from nodes(v, (*path, i))


def is_number(x) -> bool:
    """A JSON number (not a bool)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _pick(d, rng: random.Random, numbers: bool = False):
    """A random node other than the root, found by a random walk down from the root (each step to an entry of
    the object or list, uniformly, stopping on the way with chance 1/3), so that every field of every level is
    hit however many coordinates sit beside it; a number if ``numbers``; ``None`` if there is none."""
    path, node = (), d
    while True:
        entries = list(node.items()) if isinstance(node, dict) else list(enumerate(node)) if isinstance(
            node, list) else []
        if numbers:
            entries = [(k, v) for k, v in entries if any(is_number(n) for _, n in nodes(v))]
        if not entries or (path and not numbers and rng.random() < 1 / 3):
            return (path, node) if path and (is_number(node) or not numbers) else None
        key, node = rng.choice(entries)
        path = (*path, key)


def mutate_json(d, ops, rng: random.Random):
    """Apply ``ops`` (``(op, value)``) to random nodes of ``d`` in place: replace a node with ``value``, delete
    it (from its object or list), wrap it in a list, or make a number huge, negative, NaN or infinite."""
    for op, value in ops:
        picked = _pick(d, rng, numbers=op == "number")
        if picked is None:
            break
        path, node = picked
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if op == "delete":
            del parent[key]
        elif op == "wrap":
            parent[key] = [node]
        elif op == "number":
            big = node * 10**9 if isinstance(node, int) else node * 1e9  # no float() of a huge int
            parent[key] = rng.choice([big, -node, float("nan"), float("inf"), -float("inf"), 2**64, 10**400])
        else:
            parent[key] = value
    return d


def setter(path, value):
    """A mutation that sets the node at ``path`` (keys and indices from the root) to ``value``."""
    def mutate(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return mutate

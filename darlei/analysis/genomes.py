"""Genome descriptors for the diversity measures, read from the stored genome JSON.

The analysis must work on any run, including ones whose genomes were written by an older or
newer genome format, so it reads the JSON defensively instead of requiring `Genome.from_json`
to accept it. A genome is described by:

- its topology (body plan): the canonical form of the limb tree, each limb labelled with its
  attachment site and direction (theta, phi) when the genome records them, children sorted, so
  two bodies with the same plan have the same string whatever their limb ids, growth order,
  lengths, joints, gears or densities;
- its parts: the multiset of limb descriptions (each limb's parameters with its identity and
  parent reference removed, a mirror twin kept only as "has a twin", floats rounded to 1e-6),
  plus one entry for the other genome fields (torso and limb radius and density).

It follows the `darlei.unimal/1` format of `darlei.morphology.genome` (limbs under "limbs", each
with "id" and "parent", None for the torso) and falls back to the longest list of objects and
any key containing "parent" for other formats.

The genome distance is the multiset Jaccard distance of the parts: 0 for identical bodies, 1 for
bodies with no limb in common. It is a coarse measure, but it needs no simulator and it is exactly
0 between a genome and its copy.
"""

from __future__ import annotations

import itertools
import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

_IGNORED_KEYS = {"id", "parent_id", "mutation", "next_limb_id"}
_ID_KEYS = ("id", "index", "idx", "name")
_TOPOLOGY_KEYS = ("site", "theta", "phi")
"""Limb fields that belong to the body plan (with the tree): where and which way a limb grows."""
_REF_KEYS = ("twin",)
"""Limb fields naming another limb: compared only as present or absent (ids are arbitrary)."""


@dataclass(frozen=True)
class GenomeDescriptor:
    """What the diversity measures compare between two genomes."""

    topology: str
    """Canonical string of the labelled limb tree, e.g. '((())())' for a torso with 2 branches."""
    parts: tuple[tuple[str, int], ...]
    """Sorted (part description, count) pairs: the genome as a multiset of parts."""
    num_limbs: int
    """Limbs found in the genome."""


def _rounded(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in sorted(value.items())}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def _limb_list(data: Any) -> tuple[str | None, list[dict[str, Any]]]:
    """The longest list of dicts anywhere in the JSON (the limbs), and the key holding it."""
    best: tuple[str | None, list[dict[str, Any]]] = (None, [])
    stack: list[tuple[str | None, Any]] = [(None, data)]
    while stack:
        key, node = stack.pop()
        if isinstance(node, dict):
            stack.extend(node.items())
        elif isinstance(node, list):
            if node and all(isinstance(v, dict) for v in node) and len(node) > len(best[1]):
                best = (key, node)
            stack.extend((key, v) for v in node)
    return best


def _parent_key(limb: dict[str, Any]) -> str | None:
    keys = [k for k in limb if "parent" in k.lower()]
    return sorted(keys)[0] if keys else None


def _identity(limb: dict[str, Any], position: int) -> Any:
    for k in _ID_KEYS:
        if k in limb and isinstance(limb[k], (int, str)) and not isinstance(limb[k], bool):
            return limb[k]
    return position


def _node_label(limb: dict[str, Any]) -> str:
    """Where and which way a limb grows: its attachment site and direction, when recorded."""
    vals = [str(limb[k]) for k in _TOPOLOGY_KEYS if k in limb]
    return ",".join(vals) + ":" if vals else ""


def _topology(limbs: list[dict[str, Any]]) -> str:
    ids = [_identity(limb, i) for i, limb in enumerate(limbs)]
    known = set(ids)
    kids: dict[Any, list[Any]] = {i: [] for i in ids}
    roots: list[Any] = []
    for limb, ident in zip(limbs, ids, strict=True):
        pk = _parent_key(limb)
        parent = limb.get(pk) if pk else None
        if isinstance(parent, (int, str)) and parent in known and parent != ident:
            kids[parent].append(ident)
        else:
            roots.append(ident)

    labels = {ident: _node_label(limb) for limb, ident in zip(limbs, ids, strict=True)}

    def canon(node: Any, depth: int = 0) -> str:
        if depth > len(ids):  # a parent cycle: stop rather than recurse forever
            return "()"
        return ("(" + labels[node] + "".join(sorted(canon(c, depth + 1) for c in kids[node]))
                + ")")

    return "(" + "".join(sorted(canon(r) for r in roots)) + ")"


def describe(genome_json: str) -> GenomeDescriptor | None:
    """The descriptor of a genome's JSON text, or None when it is not a JSON object."""
    try:
        data = json.loads(genome_json)
    except (json.JSONDecodeError, TypeError):
        return None
    if not isinstance(data, dict):
        return None
    data = {k: v for k, v in data.items() if k not in _IGNORED_KEYS}
    key, limbs = _limb_list(data)
    parts: Counter[str] = Counter()
    for limb in limbs:
        drop = {_parent_key(limb), *_ID_KEYS}
        kept = {k: (v is not None if k in _REF_KEYS else v) for k, v in limb.items()
                if k not in drop}
        parts[json.dumps(_rounded(kept), sort_keys=True)] += 1
    rest = {k: v for k, v in data.items() if k != key}
    parts["body:" + json.dumps(_rounded(rest), sort_keys=True)] += 1
    return GenomeDescriptor(topology=_topology(limbs), parts=tuple(sorted(parts.items())),
                            num_limbs=len(limbs))


def distance(a: GenomeDescriptor, b: GenomeDescriptor) -> float:
    """Multiset Jaccard distance of the parts, in [0, 1]."""
    ca, cb = Counter(dict(a.parts)), Counter(dict(b.parts))
    union = sum((ca | cb).values())
    return 0.0 if union == 0 else 1.0 - sum((ca & cb).values()) / union


def mean_pairwise_distance(descs: Sequence[GenomeDescriptor]) -> float | None:
    """Mean distance over all unordered pairs (None with fewer than two genomes)."""
    if len(descs) < 2:
        return None
    pairs = list(itertools.combinations(descs, 2))
    return sum(distance(a, b) for a, b in pairs) / len(pairs)

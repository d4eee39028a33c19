"""Genome descriptors for the diversity measures, read from the stored genome JSON.

Genomes are parsed with `darlei.morphology.genome.Genome.from_json` (the `darlei.unimal/1`
format); a genome that does not parse (a corrupted store entry) has no descriptor and is left
out of the measures. A genome is described by:

- its topology (body plan): the canonical form of the limb tree, each limb labelled with its
  attachment site and direction (theta, phi) only, children sorted, so two bodies with the same
  plan have the same string whatever their limb ids, growth order, lengths, joints, gears or
  densities;
- its parts: the multiset of limb descriptions (site, direction, length, hinges with axis, range
  and gear, and whether the limb has a mirror twin; no id, parent or twin id; floats rounded to
  1e-6), plus one entry for the other body fields (torso and limb radius and density).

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

from darlei.errors import GenomeError
from darlei.morphology.genome import Genome, Limb


@dataclass(frozen=True)
class GenomeDescriptor:
    """What the diversity measures compare between two genomes."""

    topology: str
    """Canonical string of the labelled limb tree (see `body_plan`)."""
    parts: tuple[tuple[str, int], ...]
    """Sorted (part description, count) pairs: the genome as a multiset of parts."""
    num_limbs: int
    """Limbs in the genome."""


def body_plan(genome: Genome) -> str:
    """The limb tree with each limb labelled by site and direction, children sorted.

    A limb is written `(site:theta,phi<children>)` and the torso `(<children>)`; e.g. a torso
    with one limb pointing down that carries one limb at its end pointing along +x is
    `((torso:0,180(end:0,90)))`.
    """
    def sub(limb: Limb) -> str:
        theta, phi = limb.direction
        kids = "".join(sorted(sub(child) for child in genome.children(limb.id)))
        return f"({limb.site}:{theta},{phi}{kids})"

    return "(" + "".join(sorted(sub(child) for child in genome.children(None))) + ")"


def _r(value: float) -> float:
    return round(value, 6)


def _limb_part(limb: Limb) -> str:
    theta, phi = limb.direction
    return json.dumps({
        "site": limb.site, "theta": theta, "phi": phi, "length": _r(limb.length),
        "hinges": [[h.axis, list(h.range), _r(h.gear)] for h in limb.hinges],
        "twin": limb.twin is not None,
    }, sort_keys=True)


def _body_part(genome: Genome) -> str:
    return "body:" + json.dumps({
        "torso_radius": _r(genome.torso_radius), "torso_density": _r(genome.torso_density),
        "limb_radius": _r(genome.limb_radius), "limb_density": _r(genome.limb_density),
    }, sort_keys=True)


def describe(genome_json: str) -> GenomeDescriptor | None:
    """The descriptor of a genome's JSON text, or None when it is not a valid genome."""
    try:
        genome = Genome.from_json(genome_json)
    except GenomeError:
        return None
    parts = Counter(_limb_part(limb) for limb in genome.limbs)
    parts[_body_part(genome)] += 1
    return GenomeDescriptor(topology=body_plan(genome), parts=tuple(sorted(parts.items())),
                            num_limbs=genome.num_limbs)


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

"""Genome descriptors for the diversity measures, read from the stored genome JSON.

Genomes are parsed with `darlei.morphology.genome.Genome.from_json` (the `darlei.unimal/1`
format); a genome that does not parse (a corrupted store entry) has no descriptor and is left
out of the measures. A genome is described by its topology (body plan): the canonical form of
the limb tree, each limb labelled with its attachment site and direction (theta, phi) only,
children sorted, so two bodies with the same plan have the same string whatever their limb ids,
growth order, lengths, joints, gears or densities.

The genome distance is the selection strategies' (`darlei.morphology.distance.genome_distance`,
docs/evolution.md): limbs matched by their stable ids, 1 per limb present in one genome only,
capped parameter differences for the limbs present in both, plus the whole-body fields. It is 0
between a genome and its copy, in units of limbs, and needs no simulator; so the report's
diversity figure and `evolution.speciation.threshold` / `evolution.fitness_sharing.radius` share one scale.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

from darlei.errors import GenomeError
from darlei.morphology.distance import genome_distance
from darlei.morphology.genome import Genome, Limb


@dataclass(frozen=True)
class GenomeDescriptor:
    """What the diversity measures compare between two genomes."""

    topology: str
    """Canonical string of the labelled limb tree (see `body_plan`)."""
    genome: Genome
    """The parsed genome, for the distance."""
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


def describe(genome_json: str) -> GenomeDescriptor | None:
    """The descriptor of a genome's JSON text, or None when it is not a valid genome."""
    try:
        genome = Genome.from_json(genome_json)
    except GenomeError:
        return None
    return GenomeDescriptor(topology=body_plan(genome), genome=genome,
                            num_limbs=genome.num_limbs)


def distance(a: GenomeDescriptor, b: GenomeDescriptor) -> float:
    """The genome distance of the module docstring (0 for equal bodies, in limbs)."""
    return genome_distance(a.genome, b.genome)


def mean_pairwise_distance(descs: Sequence[GenomeDescriptor]) -> float | None:
    """Mean distance over all unordered pairs (None with fewer than two genomes)."""
    if len(descs) < 2:
        return None
    pairs = list(itertools.combinations(descs, 2))
    return sum(distance(a, b) for a, b in pairs) / len(pairs)

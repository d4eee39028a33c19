"""Species of genomes: who is close to whom by genome distance (darlei/morphology/distance.py).

Pure functions of genomes, used by speciation (darlei/evolution/strategies.py) and by the
analysis of a finished run alike.
"""

from __future__ import annotations

from collections.abc import Sequence

from darlei.morphology.distance import genome_distance
from darlei.morphology.genome import Genome


def assign_species(genomes: Sequence[Genome], threshold: float) -> list[int]:
    """Species index of each genome, given oldest first: a genome joins the first species (in
    founding order) whose founder, its oldest member and representative, is closer than
    `threshold`, else it founds a new one. The founders stay representatives for the whole
    run, so the species follow from the records alone."""
    founders: list[Genome] = []
    out: list[int] = []
    for g in genomes:
        for s, f in enumerate(founders):
            if genome_distance(g, f) < threshold:
                out.append(s)
                break
        else:
            out.append(len(founders))
            founders.append(g)
    return out

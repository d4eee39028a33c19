"""Random UNIMAL creatures (as DERL grows them) and the initial pool of unique ones (Q8/Q9 fixed, docs/morphology.md).

A random creature grows as upstream does: torso with drawn densities, one growth, then random
mutation operators until the drawn target limb count is reached. The pool draws
candidate_factor x P candidates, candidate i from `darlei.seeding.rng(seed, "candidate", i)` (Q8),
groups them by the canonical form of their body tree (Q9: topology, attachment sites,
directions, lengths and joint axes; not just the multiset of directions) and keeps one per group.
No MuJoCo import at module level.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from darlei import seeding
from darlei.config import MorphologyConfig
from darlei.errors import GenomeError
from darlei.morphology.genome import Genome, canonical_form, check_id
from darlei.morphology.mutate import OPERATORS, eligible_operators, grow_limb
from darlei.morphology.validate import check_config, validate

MAX_GROWTH_STEPS = 200
"""Operators applied at most while growing towards the target limb count."""
MAX_RESTARTS = 20
"""Fresh growths tried when a grown creature fails validation (e.g. the settle check)."""
MAX_POOL = 100_000
"""The largest pool (evolution.population's bound): 10 x as many candidates, some hours."""


def _torso(cfg: MorphologyConfig, rng: np.random.Generator, genome_id: str) -> Genome:
    torso = float(cfg.densities[int(rng.integers(len(cfg.densities)))])
    limbs = float(cfg.densities[int(rng.integers(len(cfg.densities)))])
    return Genome(id=genome_id, parent_id=None, mutation=None, torso_radius=cfg.torso_radius,
                  torso_density=torso, limb_radius=cfg.limb_radius, limb_density=limbs)


def grow_random(cfg: MorphologyConfig, rng: np.random.Generator, genome_id: str) -> Genome:
    """One random growth (as DERL's sampler), not yet validated by physics."""
    genome = _torso(cfg, rng, genome_id)
    low, high = cfg.init_limbs
    target = min(int(rng.integers(low, high + 1)), cfg.max_limbs)
    genome = grow_limb(genome, cfg, rng) or genome
    for _ in range(MAX_GROWTH_STEPS):
        if genome.num_limbs >= target:
            break
        ops = eligible_operators(genome, cfg)
        op = ops[int(rng.integers(len(ops)))]
        genome = OPERATORS[op](genome, cfg, rng) or genome
    return genome


def sample_genome(cfg: MorphologyConfig, rng: np.random.Generator, genome_id: str) -> Genome:
    """A random valid creature (rules and settle check pass); GenomeError if none after retries."""
    check_id(genome_id)
    check_config(cfg)
    last: GenomeError | None = None
    for _ in range(MAX_RESTARTS):
        genome = grow_random(cfg, rng, genome_id)
        try:
            validate(genome, cfg)
        except GenomeError as e:
            last = e
            continue
        return genome
    raise GenomeError(f"no valid creature after {MAX_RESTARTS} growths (last: {last})")


def candidate_id(id_prefix: str, index: int) -> str:
    """Candidate i of a pool is named after its seed stream, e.g. g0042."""
    return f"{id_prefix}{index:04d}"


def initial_pool(cfg: MorphologyConfig, size: int, seed: int, *, id_prefix: str = "g",
                 progress: Callable[[int, int], None] | None = None) -> list[Genome]:
    """`size` unique valid creatures out of cfg.candidate_factor x size candidates.

    `progress(done, total)` is told after every candidate grown and every creature checked
    (total: the candidates and `size`; minutes for a large pool). Deterministic for a seed. Representatives are the lowest-index candidate of each group of
    equal bodies; when there are more groups than `size`, a seeded shuffle picks which; when
    there are fewer, duplicates are added back (as upstream) so the pool is full. The result is
    ordered by candidate index.
    """
    if size < 1:
        raise GenomeError(f"pool size must be at least 1, got {size}")
    if size > MAX_POOL:
        raise GenomeError(f"pool size must be at most {MAX_POOL:,} (evolution.population's "
                          f"bound), got {size:,}")
    check_id(candidate_id(id_prefix, 0), "id prefix")
    check_config(cfg)
    total = max(cfg.candidate_factor, 1) * size
    groups: dict[str, list[int]] = {}
    candidates: dict[int, Genome] = {}
    for i in range(total):
        genome = grow_random(cfg, seeding.rng(seed, "candidate", i), candidate_id(id_prefix, i))
        candidates[i] = genome
        groups.setdefault(canonical_form(genome), []).append(i)
        if progress is not None:
            progress(i + 1, total + size)
    pick = seeding.rng(seed, "pool")
    reps = [members[0] for members in groups.values()]
    others = [i for members in groups.values() for i in members[1:]]
    order = [reps[k] for k in pick.permutation(len(reps))]
    order += [others[k] for k in pick.permutation(len(others))]
    chosen: list[int] = []
    for i in order:
        try:
            validate(candidates[i], cfg)
        except GenomeError:
            continue
        chosen.append(i)
        if progress is not None:
            progress(total + len(chosen), total + size)
        if len(chosen) == size:
            break
    if len(chosen) < size:
        raise GenomeError(f"only {len(chosen)} of {total} candidates are valid; need {size}")
    return [candidates[i] for i in sorted(chosen)]

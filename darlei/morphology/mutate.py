"""The seven UNIMAL mutation operators (DERL's, docs/morphology.md) as pure functions of (genome, cfg, rng).

Each operator returns a new genome or None when it cannot apply (e.g. no limb fits). `mutate`
picks an eligible operator uniformly (as DERL), retries it until its result changes the body and
passes validation, falls back to the other eligible operators, and raises MutationError when none
can. Mirror pairs always receive identical parameters, mirrored directions (Q1 fixed) and the
body stays exactly symmetric. No MuJoCo import at module level (validation's settle check
imports it when it runs).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TypeVar

import numpy as np

from darlei.config import MorphologyConfig
from darlei.errors import GenomeError
from darlei.morphology.genome import Genome, Hinge, Limb, mirrored_direction
from darlei.morphology.validate import check_config, check_rules, validate


class MutationError(GenomeError):
    """No operator could produce a valid, different child."""


THETAS = tuple(range(0, 360, 45))
"""Azimuths on the sampler's grid (degrees)."""
PHIS = (90, 135, 180)
"""Polar angles on the sampler's grid: horizontal, 45° down, straight down."""
AXIS_OPTIONS = (("x",), ("y",), ("x", "y"))
"""Joint-axis options, drawn uniformly (as DERL)."""

Operator = Callable[[Genome, MorphologyConfig, np.random.Generator], "Genome | None"]
T = TypeVar("T")


def _choice(rng: np.random.Generator, options: Sequence[T]) -> T:
    return options[int(rng.integers(len(options)))]


def _draw_range(cfg: MorphologyConfig, rng: np.random.Generator) -> tuple[int, int]:
    low, high = _choice(rng, cfg.joint_ranges)
    return int(low), int(high)


def draw_hinges(cfg: MorphologyConfig, rng: np.random.Generator) -> tuple[Hinge, ...]:
    axes = _choice(rng, AXIS_OPTIONS)
    hinges = []
    for axis in axes:
        hinges.append(Hinge(axis, _draw_range(cfg, rng), float(_choice(rng, cfg.gears))))
    return tuple(hinges)


def _group_of(genome: Genome, limb_id: int) -> tuple[int, ...]:
    twin = genome.limb(limb_id).twin
    return (limb_id,) if twin is None else (limb_id, twin)


def _draw_groups(genome: Genome, rng: np.random.Generator) -> tuple[tuple[int, ...], ...]:
    """All limb groups with probability 1/2, else one uniformly chosen group (as DERL)."""
    groups = genome.groups()
    if rng.random() < 0.5:
        return groups
    return (groups[int(rng.integers(len(groups)))],)


def _replace_groups(genome: Genome, groups: tuple[tuple[int, ...], ...],
                    change: Callable[[Limb], dict]) -> Genome:
    """Apply one drawn change per group, identically to both limbs of a pair."""
    limbs = {limb.id: limb for limb in genome.limbs}
    for group in groups:
        fields = change(limbs[group[0]])
        for limb_id in group:
            limbs[limb_id] = replace(limbs[limb_id], **fields)
    return genome.with_limbs(list(limbs.values()))


# --- operators --------------------------------------------------------------------------------

def grow_limb(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Add one in-plane limb or a mirror pair at a random site (Q1 fixed, docs/morphology.md)."""
    sites: list[tuple[str, int | None]] = [("torso", None)]
    sites += [(kind, limb.id) for limb in genome.limbs for kind in ("mid", "end")]
    for _ in range(cfg.grow_attempts):
        kind, owner = sites[int(rng.integers(len(sites)))]
        mirrored = owner is not None and genome.limb(owner).twin is not None
        if mirrored and owner is not None:
            n = 2
            owner = min(_group_of(genome, owner))  # grow from the canonical side of the pair
        else:
            n = 1 + int(rng.integers(2))
        if genome.num_limbs + n > cfg.max_limbs:
            continue
        length = float(_choice(rng, cfg.limb_lengths))
        hinges = draw_hinges(cfg, rng)
        theta, phi = _choice(rng, THETAS), _choice(rng, PHIS)
        if n == 2 and theta > 180:
            theta = 360 - theta  # the first limb of a pair is on the +y side
        theta, phi = (0, 180) if phi == 180 else (theta, phi)
        in_plane = mirrored_direction(theta, phi) == (theta, phi)
        if n == 1 and not in_plane:
            continue  # a single limb must keep the body symmetric
        if n == 2 and not mirrored and in_plane:
            continue  # the twin would coincide with the first limb
        new_id = genome.next_limb_id
        first = Limb(new_id, owner, kind, theta, phi, length, hinges,
                     twin=new_id + 1 if n == 2 else None)
        new = [first]
        if n == 2:
            twin_parent = genome.limb(owner).twin if mirrored and owner is not None else owner
            mt, mp = mirrored_direction(theta, phi)
            new.append(Limb(new_id + 1, twin_parent, kind, mt, mp, length, hinges, twin=new_id))
        child = genome.with_limbs(list(genome.limbs) + new, next_limb_id=new_id + n)
        try:
            check_rules(child, cfg)
        except GenomeError:
            continue
        return child
    return None


def delete_limb(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Remove a uniformly chosen leaf group (both twins of a pair)."""
    leaves = {limb.id for limb in genome.leaves()}
    groups = [g for g in genome.groups() if all(i in leaves for i in g)]
    if not groups or genome.num_limbs <= 1:
        return None
    drop = set(groups[int(rng.integers(len(groups)))])
    return genome.with_limbs([limb for limb in genome.limbs if limb.id not in drop])


def limb_params(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Give one limb group a new length; children move with the sites (validated: Q6 fixed)."""
    groups = genome.groups()
    if not groups:
        return None
    length = float(_choice(rng, cfg.limb_lengths))
    group = groups[int(rng.integers(len(groups)))]
    child = _replace_groups(genome, (group,), lambda limb: {"length": length})
    try:
        check_rules(child, cfg)
    except GenomeError:
        return genome  # the new length does not fit: unchanged, so `mutate` retries
    return child


def density(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Redraw the torso density and the (shared) limb density."""
    torso = float(_choice(rng, cfg.densities))
    limbs = float(_choice(rng, cfg.densities))
    return replace(genome, torso_density=torso, limb_density=limbs)


def joint_angle(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Redraw every hinge range of all groups or of one group."""
    if not genome.limbs:
        return None

    def change(limb: Limb) -> dict:
        return {"hinges": tuple(replace(h, range=_draw_range(cfg, rng)) for h in limb.hinges)}
    return _replace_groups(genome, _draw_groups(genome, rng), change)


def gear(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Redraw every hinge gear of all groups or of one group."""
    if not genome.limbs:
        return None

    def change(limb: Limb) -> dict:
        return {"hinges": tuple(replace(h, gear=float(_choice(rng, cfg.gears)))
                                for h in limb.hinges)}
    return _replace_groups(genome, _draw_groups(genome, rng), change)


def dof(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator) -> Genome | None:
    """Redraw the joint-axis option with fresh ranges and gears, for all groups or one."""
    if not genome.limbs:
        return None
    return _replace_groups(genome, _draw_groups(genome, rng),
                           lambda limb: {"hinges": draw_hinges(cfg, rng)})


OPERATORS: dict[str, Operator] = {
    "grow_limb": grow_limb, "joint_angle": joint_angle, "limb_params": limb_params,
    "dof": dof, "density": density, "gear": gear, "delete_limb": delete_limb,
}
"""The operators in upstream order (EVO.MUTATION_OPS)."""


def eligible_operators(genome: Genome, cfg: MorphologyConfig) -> list[str]:
    """DERL's rule: no growth at the limb limit, no deletion at <= 2 limbs, only growth at 0."""
    if genome.num_limbs == 0:
        return ["grow_limb"]
    ops = list(OPERATORS)
    if genome.num_limbs >= cfg.max_limbs:
        ops.remove("grow_limb")
    if genome.num_limbs <= 2:
        ops.remove("delete_limb")
    return ops


def mutate(genome: Genome, cfg: MorphologyConfig, rng: np.random.Generator,
           child_id: str) -> Genome:
    """One operator applied to `genome`; the child is valid, differs from it, and names it."""
    check_config(cfg)
    ops = eligible_operators(genome, cfg)
    while ops:
        op = ops[int(rng.integers(len(ops)))]
        for _ in range(cfg.mutation_attempts):
            child = OPERATORS[op](genome, cfg, rng)
            if child is None:
                break  # the operator cannot apply at all (e.g. no limb fits anywhere)
            if child.body_equal(genome):
                continue
            try:
                validate(child, cfg)
            except GenomeError:
                continue
            return child.with_id(child_id, genome.id, op)
        ops.remove(op)
    raise MutationError(f"genome {genome.id}: no mutation operator produced a valid new body")

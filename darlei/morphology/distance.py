"""A distance between two genomes, for fitness sharing, speciation and diversity figures.

Limbs are matched by their stable id (a limb keeps its id through every mutation, and ids are
never reused), so the limb trees of a parent and its child line up without a search. The
distance is a sum of per-limb terms over the union of limb ids plus terms for the whole-body
parameters:

- a limb present in one genome only (grown or deleted): TOPOLOGY_COST (1);
- a limb present in both: the weighted parameter differences below, capped at TOPOLOGY_COST, so
  changing a limb never costs more than deleting it and growing another;
- torso radius, limb radius and the two densities: scaled absolute differences.

Every term is a metric on its own values (a discrete metric, a scaled absolute difference, an
angle on the sphere, or such a metric capped, which stays one), so the sum is a pseudometric:
0 for genomes with equal bodies (ids, parents and mutation names do not count), symmetric, and
it obeys the triangle inequality. Unrelated genomes (two samples of the initial pool) share ids
by chance only, so their distance is mostly topology: about their larger limb count.

One mutation changes the distance by a bounded amount: grow_limb, delete_limb and limb_params
touch one limb group (at most 2 limbs, so at most 2); density at most DENSITY_WEIGHT x 2 x
(range / DENSITY_SCALE); joint_angle, gear and dof at most TOPOLOGY_COST per limb. No MuJoCo.
"""

from __future__ import annotations

import math

from darlei.morphology.genome import Genome, Hinge, Limb

TOPOLOGY_COST = 1.0
"""Cost of a limb present in one genome only; also the cap of a matched limb's cost."""
STRUCTURE_WEIGHT = 0.5
"""Cost of each of a matched limb's structural fields that differ: parent, site, twin."""
DIRECTION_WEIGHT = 0.5
"""Cost of directions 180 degrees apart (the angle between the two directions, scaled)."""
LENGTH_SCALE = 0.2
"""Length difference (m) that costs LENGTH_WEIGHT (the default lengths span 0.2 m)."""
LENGTH_WEIGHT = 0.25
AXIS_COST = 0.25
"""Cost of a hinge axis present in one limb only; also the cap of a matched hinge's cost."""
RANGE_SCALE = 90.0
"""Joint-limit difference (degrees) that costs RANGE_WEIGHT, per limit."""
RANGE_WEIGHT = 0.125
GEAR_SCALE = 150.0
"""Gear difference that costs GEAR_WEIGHT (the default gears span 150)."""
GEAR_WEIGHT = 0.125
DENSITY_SCALE = 500.0
"""Density difference (kg/m^3) that costs DENSITY_WEIGHT (the default densities span 500)."""
DENSITY_WEIGHT = 0.25
RADIUS_SCALE = 0.1
"""Radius difference (m) that costs RADIUS_WEIGHT."""
RADIUS_WEIGHT = 0.25


def genome_distance(a: Genome, b: Genome) -> float:
    """The distance between the bodies of `a` and `b` (see the module docstring)."""
    total = (DENSITY_WEIGHT * (abs(a.torso_density - b.torso_density)
                               + abs(a.limb_density - b.limb_density)) / DENSITY_SCALE
             + RADIUS_WEIGHT * (abs(a.torso_radius - b.torso_radius)
                                + abs(a.limb_radius - b.limb_radius)) / RADIUS_SCALE)
    ids = {limb.id for limb in a.limbs} | {limb.id for limb in b.limbs}
    by_a = {limb.id: limb for limb in a.limbs}
    by_b = {limb.id: limb for limb in b.limbs}
    for limb_id in sorted(ids):
        la, lb = by_a.get(limb_id), by_b.get(limb_id)
        if la is None or lb is None:
            total += TOPOLOGY_COST
        else:
            total += limb_distance(la, lb)
    return total


def limb_distance(a: Limb, b: Limb) -> float:
    """Cost of turning limb `a` into limb `b` (same id), at most TOPOLOGY_COST."""
    cost = STRUCTURE_WEIGHT * ((a.parent != b.parent) + (a.site != b.site) + (a.twin != b.twin))
    cost += DIRECTION_WEIGHT * direction_angle(a.direction, b.direction) / math.pi
    cost += LENGTH_WEIGHT * abs(a.length - b.length) / LENGTH_SCALE
    hinges_a = {h.axis: h for h in a.hinges}
    hinges_b = {h.axis: h for h in b.hinges}
    for axis in ("x", "y"):
        ha, hb = hinges_a.get(axis), hinges_b.get(axis)
        if ha is None and hb is None:
            continue
        cost += AXIS_COST if ha is None or hb is None else hinge_distance(ha, hb)
    return min(TOPOLOGY_COST, cost)


def hinge_distance(a: Hinge, b: Hinge) -> float:
    """Cost of changing one hinge's limits and gear (same axis), at most AXIS_COST."""
    cost = (RANGE_WEIGHT * (abs(a.range[0] - b.range[0]) + abs(a.range[1] - b.range[1]))
            / RANGE_SCALE + GEAR_WEIGHT * abs(a.gear - b.gear) / GEAR_SCALE)
    return min(AXIS_COST, cost)


def direction_angle(a: tuple[int, int], b: tuple[int, int]) -> float:
    """The angle (radians, [0, pi]) between two (theta, phi) directions in degrees."""
    if a == b:
        return 0.0
    ua, ub = _unit(*a), _unit(*b)
    dot = sum(x * y for x, y in zip(ua, ub, strict=True))
    return math.acos(max(-1.0, min(1.0, dot)))


def _unit(theta: int, phi: int) -> tuple[float, float, float]:
    t, p = math.radians(theta), math.radians(phi)
    return (math.sin(p) * math.cos(t), math.sin(p) * math.sin(t), math.cos(p))

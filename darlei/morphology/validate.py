"""The rules a UNIMAL genome must satisfy (docs/morphology.md), and a short physics check.

`check_rules` is pure geometry (Q10: analytic sphere/capsule tests instead of a MuJoCo step), so
growth and mutation can call it thousands of times cheaply. `check_settles` compiles the creature
with a floor and simulates it briefly with zero control; it imports MuJoCo only when called.
"""

from __future__ import annotations

import math

from darlei.config import MorphologyConfig
from darlei.errors import ConfigError, GenomeError
from darlei.morphology import geometry
from darlei.morphology.genome import (
    DENSITY_RANGE,
    GEAR_RANGE,
    MAX_LIMBS,
    SIZE_RANGE,
    Genome,
    check_symmetry,
    check_tree,
)
from darlei.morphology.geometry import allowed_overlap

COM_TOLERANCE = 1e-9
"""Largest |y| of the centre of mass (m) accepted as symmetric (Q2: no exact float equality)."""


def _name(limb_id: int | None) -> str:
    return "torso/0" if limb_id is None else f"limb/{limb_id}"


def check_config(cfg: MorphologyConfig) -> None:
    """ConfigError naming the first morphology field whose values a genome may not hold.

    Sampling and mutation draw genome numbers from the config; a value outside the ranges the
    genome loader accepts would make creatures that overflow the geometry or that no genome
    file could load again, so it is refused once, by name, before anything is grown.
    """
    fields: list[tuple[str, tuple[float, ...], tuple[float, float]]] = [
        ("torso_radius", (cfg.torso_radius,), SIZE_RANGE),
        ("limb_radius", (cfg.limb_radius,), SIZE_RANGE),
        ("limb_lengths", tuple(cfg.limb_lengths), SIZE_RANGE),
        ("densities", tuple(cfg.densities), DENSITY_RANGE),
        ("gears", tuple(cfg.gears), GEAR_RANGE),
    ]
    for name, values, (low, high) in fields:
        for value in values:
            if not (low <= value <= high and value > 0):
                raise ConfigError(f"morphology.{name} value {value:g} is outside what a genome "
                                  f"may hold, [{low:g}, {high:g}]")
    if cfg.max_limbs > MAX_LIMBS:
        raise ConfigError(f"morphology.max_limbs = {cfg.max_limbs} exceeds the genome's hard "
                          f"limit of {MAX_LIMBS} limbs")


def check_rules(genome: Genome, cfg: MorphologyConfig) -> None:
    """Limb count, tree, symmetry and self-intersection; GenomeError naming the first problem."""
    if genome.num_limbs < 1:
        raise GenomeError(f"genome {genome.id} has no limbs (a creature needs at least one motor)")
    if genome.num_limbs > cfg.max_limbs:
        raise GenomeError(f"genome {genome.id} has {genome.num_limbs} limbs "
                          f"(limit {cfg.max_limbs})")
    check_tree(genome)
    check_symmetry(genome)
    for limb in genome.limbs:
        if limb.parent is None:
            continue
        parent = genome.limb(limb.parent)
        if limb.site == "mid" and limb.direction == parent.direction:
            raise GenomeError(f"limb {limb.id} lies inside its parent {parent.id} "
                              "(same direction from the parent's midpoint)")
        back = geometry.unit(*limb.direction)
        pu = geometry.unit(*parent.direction)
        if all(abs(b + p) < 1e-9 for b, p in zip(back, pu, strict=True)):
            raise GenomeError(f"limb {limb.id} points back along its parent {parent.id}")
    for a, b in geometry.overlapping_pairs(genome):
        if not allowed_overlap(genome, a, b):
            raise GenomeError(f"genome {genome.id}: {_name(a)} intersects {_name(b)}")
    com_y = float(geometry.center_of_mass(genome)[1])
    if abs(com_y) > COM_TOLERANCE:
        raise GenomeError(f"genome {genome.id}: centre of mass is off the symmetry plane "
                          f"(y = {com_y:.3g} m)")


def check_settles(genome: Genome, cfg: MorphologyConfig) -> None:
    """Drop the creature on the floor with zero control for cfg.settle_time seconds.

    Rejects NaN/inf states, velocities above cfg.settle_max_velocity and MuJoCo's
    bad-acceleration warning: such a body would only blow up during training.
    """
    import mujoco
    import numpy as np

    from darlei.morphology.mjcf import to_model

    model = to_model(genome, cfg)
    data = mujoco.MjData(model)
    steps = max(1, math.ceil(cfg.settle_time / model.opt.timestep))
    for k in range(steps):
        mujoco.mj_step(model, data)
        if k % 10 == 9 or k == steps - 1:
            peak = float(np.max(np.abs(data.qvel))) if model.nv else 0.0
            if not (np.all(np.isfinite(data.qpos)) and math.isfinite(peak)):
                raise GenomeError(f"genome {genome.id}: simulation produced NaN while settling")
            if peak > cfg.settle_max_velocity:
                raise GenomeError(f"genome {genome.id}: velocity {peak:.3g} exceeds "
                                  f"{cfg.settle_max_velocity:g} while settling")
    if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
        raise GenomeError(f"genome {genome.id}: MuJoCo reported bad accelerations while settling")


def validate(genome: Genome, cfg: MorphologyConfig) -> None:
    """All rules, then the settle check; GenomeError (one line) on the first failure."""
    check_rules(genome, cfg)
    check_settles(genome, cfg)

"""Contact and constraint buffer sizes for the MuJoCo Warp backend, chosen per creature.

MuJoCo Warp allocates its buffers once: `naconmax` contacts shared by all worlds and `njmax`
constraint rows per world. Too small drops contacts (the physics silently changes); too large
wastes memory and launch width (many kernels run over the whole buffer). So the sizes come from
the creature itself: the largest contact and constraint counts seen in a short CPU rollout with
random controls, times a margin, capped by a geometric upper bound (every geom pair that may
collide, times the most contacts its shape pair can make). A step that overflows anyway is undone
by `WarpPhysics`, which doubles the buffer and reruns it (see darlei.sim.mujoco_warp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from darlei.seeding import rng

_G = mujoco.mjtGeom
# most contacts one geom pair can make in MuJoCo's primitive colliders (unordered type pairs)
_PAIR_MAX = {
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_SPHERE]): 1,
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE]): 2,
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_ELLIPSOID]): 1,
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_CYLINDER]): 4,
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_BOX]): 4,
    frozenset([_G.mjGEOM_SPHERE]): 1,
    frozenset([_G.mjGEOM_SPHERE, _G.mjGEOM_CAPSULE]): 1,
    frozenset([_G.mjGEOM_SPHERE, _G.mjGEOM_BOX]): 1,
    frozenset([_G.mjGEOM_CAPSULE]): 2,
    frozenset([_G.mjGEOM_CAPSULE, _G.mjGEOM_BOX]): 2,
    frozenset([_G.mjGEOM_BOX]): 8,
}
_OTHER_PAIR_MAX = 8
"""Convex (GJK/EPA multi-contact) pairs not in the table: a generous guess."""


@dataclass(frozen=True)
class BufferSizes:
    """Per-world buffer sizes for one creature, with the numbers they were derived from."""

    nconmax: int
    """Contacts allocated per world (MuJoCo Warp pools nconmax x nworld for all worlds)."""
    njmax: int
    """Constraint rows allocated per world (a hard per-world limit)."""
    contact_bound: int
    """Geometric upper bound on the contacts of one world."""
    row_bound: int
    """Upper bound on the constraint rows of one world (contacts at their bound, all limits)."""
    measured_ncon: int
    """Largest contact count of one world seen in the probe rollout."""
    measured_nefc: int
    """Largest constraint row count of one world seen in the probe rollout."""


def _can_collide(m: mujoco.MjModel, g1: int, g2: int) -> bool:
    """MuJoCo's default filter for a dynamic geom pair (excludes are ignored: a safe overcount)."""
    b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
    w1, w2 = int(m.body_weldid[b1]), int(m.body_weldid[b2])
    if w1 == w2:
        return False
    if not (m.geom_contype[g1] & m.geom_conaffinity[g2] or m.geom_contype[g2] & m.geom_conaffinity[g1]):
        return False
    if not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT:
        p1 = int(m.body_weldid[m.body_parentid[w1]])
        p2 = int(m.body_weldid[m.body_parentid[w2]])
        if w1 != 0 and w2 != 0 and (w1 == p2 or w2 == p1):
            return False
    return True


def _pair_max(m: mujoco.MjModel, g1: int, g2: int) -> int:
    key = frozenset([int(m.geom_type[g1]), int(m.geom_type[g2])])
    return _PAIR_MAX.get(key, _OTHER_PAIR_MAX)


def _rows_per_contact(m: mujoco.MjModel, condim: int) -> int:
    if condim == 1:
        return 1
    if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        return condim
    return 2 * (condim - 1)


def geometric_bounds(m: mujoco.MjModel) -> tuple[int, int]:
    """(contacts, constraint rows) that one world of `m` can never exceed."""
    contacts = rows = 0
    pairs = [(g1, g2) for g1 in range(m.ngeom) for g2 in range(g1 + 1, m.ngeom)
             if _can_collide(m, g1, g2)]
    pairs += [(int(m.pair_geom1[p]), int(m.pair_geom2[p])) for p in range(m.npair)]
    for g1, g2 in pairs:
        n = _pair_max(m, g1, g2)
        condim = max(int(m.geom_condim[g1]), int(m.geom_condim[g2]))
        contacts += n
        rows += n * _rows_per_contact(m, condim)
    rows += int(np.count_nonzero(m.jnt_limited)) + int(np.count_nonzero(m.dof_frictionloss))
    rows += int(np.count_nonzero(m.tendon_limited)) + 6 * m.neq
    return max(contacts, 1), max(rows, 1)


def probe_counts(m: mujoco.MjModel, *, seed: int = 0, episodes: int = 3,
                 steps: int = 400) -> tuple[int, int]:
    """Largest (ncon, nefc) of one world over short rollouts with random controls held 4 steps.

    Each episode starts from qpos0 with jittered hinge angles, so the creature falls, lands and
    flails: the contact-rich moments a policy in training goes through.
    """
    gen = rng(seed, "warp-buffer-probe")
    d = mujoco.MjData(m)
    max_con = max_efc = 0
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    scalar = np.isin(m.jnt_type, (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE))
    adr = m.jnt_qposadr[scalar]
    for _ in range(episodes):
        mujoco.mj_resetData(m, d)
        d.qpos[adr] += gen.uniform(-0.3, 0.3, adr.size)
        for k in range(steps):
            if m.nu and k % 4 == 0:
                d.ctrl[:] = gen.uniform(lo, hi)
            mujoco.mj_step(m, d)
            max_con, max_efc = max(max_con, d.ncon), max(max_efc, d.nefc)
    return max_con, max_efc


def choose_sizes(m: mujoco.MjModel, *, margin: float = 1.5, seed: int = 0) -> BufferSizes:
    """Buffer sizes for `m`: the probe's counts times `margin`, plus slack, within the bounds."""
    contact_bound, row_bound = geometric_bounds(m)
    ncon, nefc = probe_counts(m, seed=seed)
    nconmax = min(contact_bound, max(8, math.ceil(margin * ncon) + 4))
    njmax = min(row_bound, max(16, math.ceil(margin * nefc) + 16))
    return BufferSizes(nconmax=nconmax, njmax=njmax, contact_bound=contact_bound,
                       row_bound=row_bound, measured_ncon=ncon, measured_nefc=nefc)

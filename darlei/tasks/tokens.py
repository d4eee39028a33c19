"""The observation of darlei/tasks/observation.py cut into one token per limb, for networks over limbs.

A network that takes any body (ppo.network=limbs, darlei/rl/limbs.py) cannot read a flat
observation whose columns mean other things for every body. It reads tokens instead: one for
the torso, one per other body of the creature's tree (a UNIMAL limb; a leg segment of
gymnasium's ant, welded ones included), each with the same features in the same places for
every body:

- the torso token: the 12 entries of the fixed block, the world's inputs after the paper's
  (height map, goal...), and the torso's own description (its size and mass);
- a limb token: for each of its (at most `max_joints`) actuated joints in body order, the
  joint's position, velocity and previous action; its contact force and torque when it is a
  foot (a leaf of the tree, as darlei/tasks/body.py finds them); and its static description:
  where it sits (relative to its parent and to the torso at rest), its main geom (size and
  axis), its mass, each joint slot's axis, range and gear, and its place in the tree (depth,
  number of children, foot or not).

`TokenLayout` holds where each dynamic feature is in the flat observation (-1: absent) and the
static features as numbers, so the network gathers its tokens from the task's observation with
one index and nothing else changes: the task, its observation and checkpoints stay as they are.
The layout is derived from the MJCF text alone (the motors in actuator order and the feet in
body order, exactly as the task lays out its observation), so a checkpoint's `xml` rebuilds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from darlei.errors import ModelError, one_line
from darlei.tasks.observation import obs_dim

FIXED = 12
"""Entries of the fixed block at the start of every observation."""
TORSO_STATIC = 2
"""The torso's description: the size of its first geom (m) and log of its mass (kg)."""
SLOT_STATIC = 7
"""Per joint slot: axis in the limb's frame (3), range low and high (rad), gear / 100, present."""
LIMB_STATIC_BASE = 19
"""Per limb besides its slots: position in the parent's frame (3), rest position and main-geom
axis in the torso's frame (3 + 3), the main geom's radius and half-length (2) and its centre in
the limb's frame (3), log mass (1), depth, children and foot (3), welded (no joint) (1)."""
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)


def limb_dynamic(max_joints: int, full_foot_wrench: bool) -> int:
    """Dynamic features of a limb token: position, velocity and previous action per joint slot,
    then the foot's force and torque (their norms, or the full 6 with the full foot wrench)."""
    return 3 * max_joints + (6 if full_foot_wrench else 2)


def limb_static(max_joints: int) -> int:
    """Static features of a limb token."""
    return LIMB_STATIC_BASE + SLOT_STATIC * max_joints


@dataclass(frozen=True)
class TokenLayout:
    """Where a body's tokens come from in its flat observation, and its static description."""

    obs_dim: int
    """Width of the flat observation the layout reads."""
    act_dim: int
    """Actions (motors), in actuator order."""
    max_joints: int
    """Joint slots per limb token."""
    torso_cols: np.ndarray
    """(12 + W,) observation columns of the torso token's dynamic features."""
    torso_static: np.ndarray
    """(TORSO_STATIC,) the torso's description."""
    limb_cols: np.ndarray
    """(L, limb_dynamic) observation columns of each limb's dynamic features; -1: absent (an
    empty joint slot, or force and torque of a limb that is not a foot)."""
    limb_static: np.ndarray
    """(L, limb_static) each limb's description."""
    parent: np.ndarray
    """(L,) the token of each limb's parent: 0 the torso, i + 1 limb i."""
    act_slot: np.ndarray
    """(A,) where each action comes from: limb index x max_joints + slot."""
    limb_names: tuple[str, ...]
    """The limbs' body names (for messages)."""

    @property
    def num_limbs(self) -> int:
        return int(self.limb_cols.shape[0])

    @property
    def torso_dynamic(self) -> int:
        return int(self.torso_cols.shape[0])


def layout_from_xml(xml: str, full_foot_wrench: bool = False, world_inputs: int = 0,
                    max_joints: int = 2, max_limbs: int | None = None) -> TokenLayout:
    """The token layout of the creature in `xml` (see the module docstring); ModelError in one
    line for a body a network of `max_joints` joint slots (and `max_limbs` limbs) cannot take."""
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as e:
        raise ModelError(f"MJCF does not compile: {one_line(e)}") from None
    return token_layout(model, full_foot_wrench, world_inputs, max_joints, max_limbs)


def token_layout(model: mujoco.MjModel, full_foot_wrench: bool = False, world_inputs: int = 0,
                 max_joints: int = 2, max_limbs: int | None = None) -> TokenLayout:
    """The token layout of the one creature of `model` (its free-jointed root's tree)."""
    roots = [int(model.jnt_bodyid[j]) for j in range(model.njnt) if model.jnt_type[j] == _FREE]
    if len(roots) != 1:
        raise ModelError("a network over limbs needs a creature with exactly one free-jointed "
                         "root body")
    root = roots[0]
    limbs = [b for b in range(model.nbody) if model.body_rootid[b] == root and b != root]
    if max_limbs is not None and len(limbs) > max_limbs:
        raise ModelError(f"the body has {len(limbs)} limbs; the network over limbs takes at most "
                         f"{max_limbs} (ppo.limbs.max_limbs)")
    has_child = {int(model.body_parentid[b]) for b in limbs}
    feet = [b for b in limbs if b not in has_child]
    token_of = {root: 0} | {b: i + 1 for i, b in enumerate(limbs)}
    motors = [int(model.actuator_trnid[a, 0]) for a in range(model.nu)]
    slot_of: dict[int, tuple[int, int]] = {}  # actuated joint -> (limb index, slot)
    for i, b in enumerate(limbs):
        actuated = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b and j in motors]
        if len(actuated) > max_joints:
            name = model.body(b).name or f"body{b}"
            raise ModelError(f"limb {name!r} has {len(actuated)} actuated joints; the network "
                             f"over limbs takes at most {max_joints} per limb "
                             "(ppo.limbs.max_joints)")
        for s, j in enumerate(actuated):
            slot_of[j] = (i, s)
    unplaced = [j for j in motors if j not in slot_of]
    if unplaced:
        raise ModelError(f"joint {model.joint(unplaced[0]).name!r} is driven by a motor but is "
                         "not on a limb of the creature")
    a, f, wide = model.nu, len(feet), 6 if full_foot_wrench else 2
    qpos0, qvel0, feet0 = FIXED, FIXED + a, FIXED + 2 * a
    act0 = feet0 + wide * f
    assert act0 + a == obs_dim(a, f, full_foot_wrench)
    cols = np.full((len(limbs), limb_dynamic(max_joints, full_foot_wrench)), -1, np.int64)
    for m, j in enumerate(motors):
        i, s = slot_of[j]
        cols[i, s], cols[i, max_joints + s], cols[i, 2 * max_joints + s] = qpos0 + m, qvel0 + m, act0 + m
    for k, b in enumerate(feet):
        i = limbs.index(b)
        if full_foot_wrench:  # force (3) then torque (3) per foot
            cols[i, 3 * max_joints:] = feet0 + 6 * k + np.arange(6)
        else:  # the norms: every foot's force, then every foot's torque
            cols[i, 3 * max_joints:] = (feet0 + k, feet0 + f + k)
    act_slot = np.array([slot_of[j][0] * max_joints + slot_of[j][1] for j in motors], np.int64)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    torso_rot = data.xmat[root].reshape(3, 3)
    static = np.stack([_limb_static(model, data, b, root, torso_rot, has_child,
                                    [j for j in range(model.njnt) if model.jnt_bodyid[j] == b
                                     and j in slot_of], max_joints, motors)
                       for b in limbs]) if limbs else np.zeros((0, limb_static(max_joints)))
    total = act0 + a + world_inputs
    torso_cols = np.concatenate([np.arange(FIXED), act0 + a + np.arange(world_inputs)])
    torso_geom = _main_geom(model, root)
    torso_size = float(model.geom_size[torso_geom, 0]) if torso_geom is not None else 0.0
    return TokenLayout(
        obs_dim=total, act_dim=a, max_joints=max_joints, torso_cols=torso_cols,
        torso_static=np.array([torso_size, math.log(max(float(model.body_mass[root]), 1e-6))],
                              np.float32),
        limb_cols=cols, limb_static=static.astype(np.float32),
        parent=np.array([token_of[int(model.body_parentid[b])] for b in limbs], np.int64),
        act_slot=act_slot, limb_names=tuple(model.body(b).name or f"body{b}" for b in limbs))


def _main_geom(model: mujoco.MjModel, body: int) -> int | None:
    """The body's first geom (a UNIMAL limb's capsule), or None for a body without geoms."""
    n = int(model.body_geomnum[body])
    return int(model.body_geomadr[body]) if n > 0 else None


def _limb_static(model: mujoco.MjModel, data: mujoco.MjData, b: int, root: int,
                 torso_rot: np.ndarray, has_child: set[int],
                 joints: list[int], max_joints: int, motors: list[int]) -> np.ndarray:
    """One limb's static features (see LIMB_STATIC_BASE and SLOT_STATIC)."""
    g = _main_geom(model, b)
    if g is not None:
        radius = float(model.geom_size[g, 0])
        half = float(model.geom_size[g, 1]) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE \
            else 0.0
        centre = model.geom_pos[g]
        axis_world = data.geom_xmat[g].reshape(3, 3)[:, 2]
    else:
        radius, half, centre, axis_world = 0.0, 0.0, np.zeros(3), np.zeros(3)
    rel = torso_rot.T @ (data.xpos[b] - data.xpos[root])
    depth, p = 0, b
    while p != root:
        depth, p = depth + 1, int(model.body_parentid[p])
    children = sum(1 for c in range(model.nbody) if int(model.body_parentid[c]) == b and c != b)
    head = [*model.body_pos[b], *rel, *(torso_rot.T @ axis_world), radius, half, *centre,
            math.log(max(float(model.body_mass[b]), 1e-6)), depth, children,
            float(b not in has_child), float(not joints)]
    slots = np.zeros((max_joints, SLOT_STATIC))
    for s, j in enumerate(joints):
        low, high = (model.jnt_range[j] if model.jnt_limited[j] else (-math.pi, math.pi))
        gear = float(model.actuator_gear[motors.index(j), 0])
        slots[s] = [*model.jnt_axis[j], low, high, gear / 100.0, 1.0]
    out = np.concatenate([np.asarray(head, np.float64), slots.reshape(-1)])
    assert out.shape[0] == limb_static(max_joints)
    return out

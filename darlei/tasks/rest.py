"""A body at rest, measured once at load: how far above the floor it starts, where its torso
settles with zero control, and which limbs touch their parent in the initial pose.

These decide how a brought MJCF is judged. darlei places its own creatures standing, lowest
point 5 cm above the floor, so the paper's fall rule (a fraction of the initial height) means
"the torso sank to half its standing height". DERL's files spawn the body 0.2 m in the air, and a
low body settles below half of that spawn height: with the initial height as reference it
"falls" in its first steps. For such a body the reference is the height it settles at.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from darlei.errors import ModelError

STANDING_GAP = 0.1
"""A body whose lowest point starts at most this far (m) above the floor starts standing (darlei
places its creatures 0.05 m above); one higher up was spawned in the air (DERL: 0.2 m)."""
SETTLE_MIN_S = 1.0
"""Seconds simulated at least before the settled height is read."""
SETTLE_MAX_S = 5.0
"""Seconds after which a body still moving does not settle (a ModelError). Measured on darlei
creatures raised 0.2 m: 36 of 100 still sank more than 2 cm in their fifth quarter second (long
legs folding under zero control), and 2 of 300 tall ones that topple and roll were still only
after 3.5-4 s."""
SETTLE_WINDOW_S = 0.25
"""The settled height is the median torso height over the last window of this length."""
SETTLE_TOLERANCE = 0.01
"""Largest torso height range (m) over the last window of a body that has settled."""
FLY_OFF = 1.0
"""A torso rising this far (m) above its start while settling flies off (a ModelError)."""

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_BAD = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC)


def initial_data(model: mujoco.MjModel) -> mujoco.MjData:
    """The task's start pose (root as in the MJCF, every other joint at 0, at rest), forwarded."""
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[1:]] = 0.0
    mujoco.mj_forward(model, data)
    return data


def start_gap(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Smallest distance (m) from a creature geom that collides with a floor plane to that plane
    in the start pose (negative: the body starts inside the floor); inf with no such pair."""
    planes = [g for g in range(model.ngeom)
              if model.geom_bodyid[g] == 0 and model.geom_type[g] == _PLANE]
    gap = math.inf
    for p in planes:
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == 0:
                continue
            if not (model.geom_contype[g] & model.geom_conaffinity[p]
                    or model.geom_conaffinity[g] & model.geom_contype[p]):
                continue
            gap = min(gap, mujoco.mj_geomDistance(model, data, p, g, 10.0, None))
    return gap


def parent_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> int:
    """Contacts in `data` between a body and its parent, by MuJoCo's own rule for filterparent
    (bodies welded together count as one; contacts with the world are not parent contacts)."""
    weld, parent = model.body_weldid, model.body_parentid
    count = 0
    for c in data.contact[:data.ncon]:
        w1, w2 = weld[model.geom_bodyid[c.geom1]], weld[model.geom_bodyid[c.geom2]]
        if w1 == 0 or w2 == 0:
            continue
        count += int(w1 == weld[parent[w2]] or w2 == weld[parent[w1]])
    return count


def _touches_floor(model: mujoco.MjModel, data: mujoco.MjData) -> bool:
    body = model.geom_bodyid
    return any((body[c.geom1] == 0) != (body[c.geom2] == 0) for c in data.contact[:data.ncon])


def settle(model: mujoco.MjModel) -> float:
    """Median torso (root) height over the last SETTLE_WINDOW_S of a zero-control simulation of
    one copy from the start pose, once it has run SETTLE_MIN_S and the torso has stopped moving;
    a ModelError (one line) when it goes unstable, flies off, falls through the floor, floats
    or is still moving at SETTLE_MAX_S."""
    data = initial_data(model)
    start = float(data.qpos[2])
    window = max(1, round(SETTLE_WINDOW_S / model.opt.timestep))
    first = max(1, math.ceil(SETTLE_MIN_S / SETTLE_WINDOW_S - 1e-9))
    last = max(first, math.ceil(SETTLE_MAX_S / SETTLE_WINDOW_S - 1e-9))
    z = np.empty(window)
    for w in range(last):
        for i in range(window):
            mujoco.mj_step(model, data)
            z[i] = data.qpos[2]
        bad = any(data.warning[k].number for k in _BAD)
        if bad or not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            raise ModelError("the body does not settle: its simulation with zero control goes "
                             "unstable (NaN or MuJoCo's bad-acceleration warning)")
        if z.max() > start + FLY_OFF:
            raise ModelError(f"the body does not settle: with zero control its torso flies off "
                             f"(rises to {z.max():.3g} m from {start:.3g} m)")
        if z.min() < 0.0:
            raise ModelError(f"the body does not settle: with zero control its torso falls "
                             f"through the floor (to {z.min():.3g} m)")
        if w + 1 >= first and z.max() - z.min() <= SETTLE_TOLERANCE:
            height = float(np.median(z))
            if not _touches_floor(model, data):
                raise ModelError(f"the body does not settle on the floor: with zero control it "
                                 f"stays in the air (torso at {height:.3g} m, no floor contact)")
            return height
    raise ModelError(f"the body does not settle: with zero control its torso still moves "
                     f"{z.max() - z.min():.3g} m in the last {SETTLE_WINDOW_S:g} s of "
                     f"{last * window * model.opt.timestep:.3g} s")

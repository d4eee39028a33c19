"""A free object (DERL's box or ball) in a world, and DERL's reach-then-push reward.

The object is a free body added to the world spec after the creature, so each physics world's
qpos gains its 7 coordinates (position, quaternion) and qvel its 6 (linear velocity in the
world, angular velocity in its own frame, MuJoCo's free-joint convention) after the creature's.
The creature gets sites ("_darlei_touch/<i>") at both ends and the middle of each capsule and at
the centre of each other geom, with a position sensor each after its own sensors: the points
whose distance to the object is the reach distance (DERL's limb bottom, limb middle and torso
sites).

Reward (DERL's MVT, on darlei's scale: docs/worlds.md): with d_ao the least 3-D distance from any
creature point to the object (the 6 face centres of a box, the surface of a ball) and d_og the
object's xy distance to the goal, reach = (d_ao before - d_ao after) / dt, plus the success bonus
once, on the first step with d_ao <= margin (which latches `reached`); once reached, push =
(d_og before - d_og after) / dt, plus the success bonus on every step with d_og <= margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from darlei.worlds.base import Frame, rotate, success_bonus, torso_frame

OBJECT_NQ, OBJECT_NV = 7, 6
OBJECT_OBS = 12
"""Observation entries of the object vector (module `object_vector`)."""
SITE_PREFIX = "_darlei_touch/"


@dataclass(frozen=True)
class ObjectSpec:
    """A free box (half-side) or ball (radius), with its contact properties."""

    kind: str
    """'box' or 'ball'."""
    half: float
    """Half-side of the box or radius of the ball (m)."""
    mass: float = 0.0
    """Mass (kg); 0: from density."""
    density: float = 1000.0
    condim: int = 3
    friction: tuple[float, float, float] = (0.7, 0.1, 0.1)
    solref: tuple[float, float] | None = None
    priority: int = 0


BOX = ObjectSpec("box", 0.2, mass=1.0)
"""DERL's MVT box: a 0.4 m cube of 1 kg, condim 3, friction 0.7."""


def add_object(spec: mujoco.MjSpec, obj: ObjectSpec, name: str = "object") -> None:
    """Add the free object to the world body (after the creature, so its qpos follows)."""
    body = spec.worldbody.add_body(name=name, pos=[0.0, 0.0, -10.0])
    body.add_freejoint(name=name)
    kind = mujoco.mjtGeom.mjGEOM_BOX if obj.kind == "box" else mujoco.mjtGeom.mjGEOM_SPHERE
    size = [obj.half] * 3 if obj.kind == "box" else [obj.half, 0.0, 0.0]
    g = body.add_geom(name=name, type=kind, size=size, condim=obj.condim,
                      friction=list(obj.friction), priority=obj.priority,
                      rgba=[0.2, 0.45, 0.9, 1.0])
    if obj.mass > 0:
        g.mass = obj.mass
    else:
        g.density = obj.density
    if obj.solref is not None:
        g.solref = list(obj.solref)


def touch_points(agent: mujoco.MjModel) -> list[tuple[int, np.ndarray]]:
    """(body id, position in the body frame) of the creature's reach points (module docstring)."""
    capsule = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
    out: list[tuple[int, np.ndarray]] = []
    for g in range(agent.ngeom):
        b = int(agent.geom_bodyid[g])
        if b == 0:
            continue
        pos = agent.geom_pos[g].copy()
        if agent.geom_type[g] == capsule:
            axis = np.zeros(3)
            mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, agent.geom_size[g, 1]]),
                                  agent.geom_quat[g])
            out += [(b, pos - axis), (b, pos), (b, pos + axis)]
        else:
            out.append((b, pos))
    return out


def add_touch_sensors(spec: mujoco.MjSpec, agent: mujoco.MjModel) -> int:
    """Add the reach points as sites with position sensors; the sensordata entries added."""
    bodies = list(spec.bodies)  # worldbody first, then depth-first: the compiled order
    points = touch_points(agent)
    for i, (b, pos) in enumerate(points):
        name = f"{SITE_PREFIX}{i}"
        bodies[b].add_site(name=name, pos=pos.tolist(), size=[0.01, 0.0, 0.0],
                           group=5, rgba=[0, 0, 0, 0])
        spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=name)
    return 3 * len(points)


def box_faces(qpos: torch.Tensor, half: float) -> torch.Tensor:
    """(N, 6, 3) the face centres of boxes at qpos (N, 7)."""
    eye = torch.eye(3, dtype=qpos.dtype, device=qpos.device) * half
    local = torch.cat((eye, -eye))  # (6, 3)
    n = qpos.shape[0]
    quat = qpos[:, 3:7].unsqueeze(1).expand(n, 6, 4)
    return qpos[:, None, 0:3] + rotate(quat.reshape(-1, 4), local.repeat(n, 1)).view(n, 6, 3)


def reach_distance(points: torch.Tensor, obj_qpos: torch.Tensor, obj: ObjectSpec) -> torch.Tensor:
    """(N,) least distance from the creature's points (N, P, 3) to the object: to a box's face
    centres (DERL's sites), to a ball's centre (DERL's)."""
    if obj.kind == "box":
        d = torch.cdist(points, box_faces(obj_qpos, obj.half))  # (N, P, 6)
        return d.flatten(1).amin(1)
    return torch.linalg.vector_norm(points - obj_qpos[:, None, 0:3], dim=-1).amin(1)


def reach_push(d_ao_before: torch.Tensor, d_ao: torch.Tensor, d_og_before: torch.Tensor,
               d_og: torch.Tensor, reached: torch.Tensor, dt: float, margin: float,
               bonus: float) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """(terms, reached after this step) of DERL's reach-then-push reward (module docstring)."""
    first = (d_ao <= margin) & ~reached
    now = reached | first
    f = d_ao.dtype
    terms = {
        "reach": (d_ao_before - d_ao) / dt,
        "reach_bonus": first.to(f) * bonus,
        "push": now.to(f) * (d_og_before - d_og) / dt,
        "goal_bonus": (now & (d_og <= margin)).to(f) * bonus,
    }
    return terms, now


def object_vector(qpos: torch.Tensor, qvel: torch.Tensor, obj_qpos: torch.Tensor,
                  obj_qvel: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """(N, 12) DERL's `obj` observation, each 3-vector in the torso frame: object minus torso
    position, object minus torso linear velocity, the object's angular velocity (turned from its
    own frame into the world first: DERL's rough edge R9 turned it as if it were in the world
    already), goal (N, 3) minus torso position."""
    torso_q = qpos[:, 3:7]
    ang = rotate(obj_qpos[:, 3:7], obj_qvel[:, 3:6])
    parts = (obj_qpos[:, 0:3] - qpos[:, 0:3], obj_qvel[:, 0:3] - qvel[:, 0:3], ang,
             goal - qpos[:, 0:3])
    return torch.cat([torso_frame(torso_q, p) for p in parts], -1)


class Pushing:
    """The per-env state of a push task: goals, the latched `reached`, the last distances; and
    its reward terms and object vector (module docstring)."""

    def __init__(self, obj: ObjectSpec, margin: float) -> None:
        self.obj, self.margin = obj, margin

    def bind(self, num_envs: int, dt: float, device: torch.device) -> None:
        f64 = torch.float64
        self.goals = torch.zeros(num_envs, 3, dtype=f64, device=device)
        """(N, 3) each env's goal for the object's centre."""
        self.start_pos = torch.zeros(num_envs, 3, dtype=f64, device=device)
        """(N, 3) where each env's object started (DERL's metrics measure from there)."""
        self.reached = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self.d_ao = torch.zeros(num_envs, dtype=f64, device=device)
        self.d_og = torch.zeros(num_envs, dtype=f64, device=device)
        self.dt, self.bonus = dt, success_bonus(dt)

    def distances(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor]:
        """(d_ao, d_og) (N,) of the state in `frame`."""
        points = frame.sensors.view(frame.sensors.shape[0], -1, 3)
        d_ao = reach_distance(points, frame.obj_qpos, self.obj)
        d_og = torch.linalg.vector_norm(frame.obj_qpos[:, 0:2] - self.goals[:, 0:2], dim=-1)
        return d_ao, d_og

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        d_ao, d_og = self.distances(frame)
        self.d_ao[ids], self.d_og[ids] = d_ao[ids], d_og[ids]
        self.reached[ids] = False

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor], weight: float) -> None:
        """Replace the paper's progress term (0) by reach and push (x weight), add the
        bonuses."""
        d_ao, d_og = self.distances(frame)
        task, self.reached = reach_push(self.d_ao, d_ao, self.d_og, d_og, self.reached,
                                        self.dt, self.margin, self.bonus)
        self.d_ao, self.d_og = d_ao, d_og
        terms["progress"] = torch.zeros_like(d_ao)
        task["reach"] = weight * task["reach"]
        task["push"] = weight * task["push"]
        terms.update(task)

    def vector(self, frame: Frame) -> torch.Tensor:
        """(N, 12) the object vector of `frame`."""
        return object_vector(frame.qpos, frame.qvel, frame.obj_qpos, frame.obj_qvel, self.goals)


def resting(xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(qpos (n, 7), qvel (n, 6)) of objects at rest, level, with centres xyz (n, 3)."""
    n = xyz.shape[0]
    q = torch.zeros(n, OBJECT_NQ, dtype=torch.float64, device=xyz.device)
    q[:, 0:3] = xyz
    q[:, 3] = 1.0
    return q, torch.zeros(n, OBJECT_NV, dtype=torch.float64, device=xyz.device)

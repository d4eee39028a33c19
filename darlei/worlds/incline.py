"""DERL's incline tasks: walk up a floor tilted 10 degrees, rising towards +x (incline), or push
a box up it (push_box_incline, `PushBoxInclineWorld`).

The creature's floor plane (every plane on the world body) is pitched by the angle, through the
env's origin, so the ground under x is x tan(angle). The creature starts as in its MJCF, the
whole start pose turned by the same pitch about the origin: it keeps its clearance above the
slope and leans into it (DERL pitched its agent likewise). Falls are measured vertically above
the slope (DERL's analytic map) at DERL's ratio for the inclines, 0.2 of the reference height;
the episode ends (terminated) when the torso comes within `task.incline.edge_margin` of the sides of
DERL's 40 m wide floor. The progress term is the speed along the slope: the speed towards +x
divided by cos(angle) (DERL's x-velocity / cos 10 degrees). No observation entries are added.
"""

from __future__ import annotations

import math

import mujoco
import torch

from darlei.config import TaskConfig
from darlei.worlds.base import Frame, World, quat_mul, rotate
from darlei.worlds.objects import (
    OBJECT_NQ,
    OBJECT_NV,
    OBJECT_OBS,
    ObjectSpec,
    Pushing,
    add_object,
    add_touch_sensors,
    resting,
)

ANGLE_DEG = 10.0
"""Slope of the floor (DERL's)."""
HALF_WIDTH = 20.0
"""Half the width (m) of DERL's incline floor: its sides end the episode."""
FALL_FRACTION = 0.2
"""DERL's STAND_HEIGHT_RATIO for the inclines."""


def pitch_quat(angle_rad: float) -> list[float]:
    """The quaternion of a rotation by `angle_rad` about +y (w-x-y-z)."""
    return [math.cos(angle_rad / 2), 0.0, math.sin(angle_rad / 2), 0.0]


def tilt_floor(spec: mujoco.MjSpec, quat: list[float]) -> None:
    """Turn every plane on the world body by `quat` about its own centre."""
    for g in spec.worldbody.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_PLANE:
            g.quat = quat


class InclineWorld(World):
    """The floor pitched by ANGLE_DEG; the creature's start pose pitched with it."""

    name = "incline"
    fall_fraction = FALL_FRACTION

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device,
                 angle_deg: float = ANGLE_DEG) -> None:
        self.cfg = cfg
        self.angle = math.radians(angle_deg)
        # rising towards +x: the floor's normal leans to -x, a rotation by -angle about +y
        self.quat = pitch_quat(-self.angle)
        self._q = torch.tensor(self.quat, dtype=torch.float64, device=device)

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        tilt_floor(spec, self.quat)

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        self.pitch(qpos)
        qpos[:, 0:2] += origins[ids]
        return None

    def pitch(self, qpos: torch.Tensor) -> None:
        """Turn start poses (n, nq), root about the origin, by the floor's pitch, in place."""
        q = self._q.expand(qpos.shape[0], 4)
        qpos[:, 0:3] = rotate(q, qpos[:, 0:3])
        qpos[:, 3:7] = quat_mul(q, qpos[:, 3:7])

    def ground(self, xy: torch.Tensor) -> torch.Tensor:
        return xy[:, 0] * math.tan(self.angle)

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        terms["progress"] = terms["progress"] / math.cos(self.angle)

    def ends(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor]:
        side = (frame.qpos[:, 1] - frame.origins[:, 1]).abs() >= HALF_WIDTH - self.cfg.world_options.edge_margin
        return side, torch.zeros_like(side)


PUSH_ANGLE_DEG = 10.0
BOX_AHEAD = 2.4
"""The box starts this far (m, along x) ahead of the creature (DERL's -35 against -37.4)."""
GOAL_AHEAD = 72.4
"""The goal lies this far (m, along x) ahead of the creature (DERL's +35 against -37.4)."""
PUSH_BOX = ObjectSpec("box", 0.2, mass=2.0)
"""DERL's push_box_incline box: a 0.4 m cube of 2 kg."""
PUSH_MARGIN = 0.5
"""DERL's success margin of push_box_incline (m)."""
LIFT = 0.01
"""Gap (m) between the box's bottom face and the slope at the start."""


class PushBoxInclineWorld(InclineWorld):
    """The incline with DERL's 2 kg box 2.4 m ahead and a goal 72.4 m ahead, up the slope.

    The box starts lying on the slope, turned with it (DERL dropped it level from 0.1 m, so it
    landed on an edge), at rest. Reward: reach-then-push (darlei.worlds.objects) with DERL's
    margin 0.5 m instead of the progress term; observation: the object vector (12)."""

    name = "push_box_incline"
    object_nq, object_nv = OBJECT_NQ, OBJECT_NV
    obs_size = OBJECT_OBS

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        super().__init__(cfg, seed, device, angle_deg=PUSH_ANGLE_DEG)
        self.push = Pushing(PUSH_BOX, PUSH_MARGIN)

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        super().add_to(spec, agent)
        add_object(spec, self.push.obj, name="box")
        self.extra_sensors = add_touch_sensors(spec, agent)

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        self.push.bind(num_envs, dt, device)

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        super().place(ids, qpos, origins, targets)
        o, half = origins[ids], self.push.obj.half
        normal = torch.tensor([-math.sin(self.angle), 0.0, math.cos(self.angle)],
                              dtype=torch.float64, device=o.device)
        x = o[:, 0] + BOX_AHEAD
        on_slope = torch.stack((x, o[:, 1], self.ground(torch.stack((x, o[:, 1]), -1))), -1)
        obj_q, obj_v = resting(on_slope + (half + LIFT) * normal)
        obj_q[:, 3:7] = self._q
        gx = o[:, 0] + GOAL_AHEAD
        self.push.goals[ids] = torch.stack(
            (gx, o[:, 1], self.ground(torch.stack((gx, o[:, 1]), -1)) + half), -1)
        self.push.start_pos[ids] = obj_q[:, 0:3]
        return obj_q, obj_v

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        self.push.start(frame, ids)

    def observe(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor:
        return self.push.vector(frame)

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        self.push.reward(frame, terms, self.cfg.progress_weight)

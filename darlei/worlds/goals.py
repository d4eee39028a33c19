"""DERL's goal tasks on flat ground: patrol (back and forth between two goals) and point
navigation (one goal drawn anywhere in a walled 100 x 100 m arena).

The goal is the task's target: the paper's angle-to-target and heading columns point at it, and
the progress term is the speed towards it (DERL's 100 x the distance gained, on darlei's scale
of 1/dt per metre: docs/worlds.md). Reaching it (torso within SUCCESS_MARGIN in xy) pays the
success bonus: once per reach in patrol, whose goal then moves to the other end; on every step
inside the margin in point navigation (DERL's), whose goal stays. The observation gains the
goal vector: goal minus torso position (3-D; the goal on the ground), in the torso frame.
"""

from __future__ import annotations

import mujoco
import torch

from darlei.config import TaskConfig
from darlei.seeding import derive_seed
from darlei.worlds.base import (
    Frame,
    World,
    add_walls,
    draw_uniform,
    success_bonus,
    torso_frame,
)

GOAL_SIZE = 3
"""Observation entries of the goal vector."""
SUCCESS_MARGIN = 0.5
"""Distance (m, xy) from the goal that counts as reaching it (DERL's)."""
PATROL_HALF_LENGTH = 5.0
"""The patrol goals lie this far (m) either side of the arena's centre along x (DERL's)."""
NAV_GOAL_X = (-43.5, 43.4)
NAV_GOAL_Y = (-39.5, 39.4)
"""Ranges (m, from the start point, 0.1 m grid) of point navigation's goal: DERL's
x in [6.5, 93.4], y in [-39.5, 39.4] of a 100 x 100 m arena entered at its centre (50, 0)."""
ARENA_HALF = 50.0
"""Half the side (m) of point navigation's walled arena (DERL's 100 x 100 m)."""


def goal_vector(frame: Frame, goal_xy: torch.Tensor, goal_z: float = 0.0) -> torch.Tensor:
    """(N, 3) goal minus torso position, in the torso frame."""
    q = frame.qpos
    rel = torch.cat((goal_xy - q[:, 0:2], (goal_z - q[:, 2]).unsqueeze(-1)), -1)
    return torso_frame(q[:, 3:7], rel)


class _GoalWorld(World):
    obs_size = GOAL_SIZE

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        self.cfg = cfg
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(derive_seed(seed, "world", self.name))
        self.reached = torch.zeros(0, dtype=torch.bool)
        self._bonus = 0.0

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        self.reached = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self.reaches = torch.zeros(num_envs, dtype=torch.int64, device=device)
        """Goals reached in the current episode (patrol's DERL metric counts them)."""
        self._bonus = success_bonus(dt)

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        self.reached[ids] = False
        self.reaches[ids] = 0

    def observe(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor:
        return goal_vector(frame, frame.targets)

    def _inside(self, frame: Frame) -> torch.Tensor:
        d = torch.linalg.vector_norm(frame.targets - frame.qpos[:, 0:2], dim=-1)
        return d <= SUCCESS_MARGIN

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        terms["success"] = self.reached.to(frame.progress.dtype) * self._bonus


class PatrolWorld(_GoalWorld):
    """Patrol: start at (-5, 0); the goal is (+5, 0), then (-5, 0) once reached, and so on."""

    name = "patrol"
    moves_targets = True

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> None:
        qpos[:, 0] += origins[ids, 0] - PATROL_HALF_LENGTH
        qpos[:, 1] += origins[ids, 1]
        targets[ids] = origins[ids]
        targets[ids, 0] += PATROL_HALF_LENGTH
        return None

    def advance(self, frame: Frame) -> None:
        self.reached = self._inside(frame)
        self.reaches += self.reached
        # the goal flips to the other end: mirror it through the arena's centre (the origin)
        o, t = frame.origins, frame.targets
        flipped = torch.stack((2 * o[:, 0] - t[:, 0], t[:, 1]), -1)
        t.copy_(torch.where(self.reached.unsqueeze(-1), flipped, t))


class PointNavWorld(_GoalWorld):
    """Point navigation: start at the centre of DERL's walled 100 x 100 m arena, the goal drawn
    per episode from the seed."""

    name = "point_nav"

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        add_walls(spec, (-ARENA_HALF, ARENA_HALF), ARENA_HALF)

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> None:
        n = ids.numel()
        gx = draw_uniform(self._gen, n, *NAV_GOAL_X, 0.1).to(origins.device)
        gy = draw_uniform(self._gen, n, *NAV_GOAL_Y, 0.1).to(origins.device)
        qpos[:, 0:2] += origins[ids]
        targets[ids] = origins[ids] + torch.stack((gx, gy), -1)
        return None

    def advance(self, frame: Frame) -> None:
        self.reached = self._inside(frame)  # paid on every step inside (DERL's)
        self.reaches += self.reached

"""DERL's manipulation world (MVT): variable terrain and a box to push to a goal.

The corridors, tiles, spawn, fall test, edges and height map are the variable world's
(`darlei.worlds.variable`, `task.<world>.terrain_*`). Each physics world also holds DERL's box, a 0.4 m
cube of 1 kg (`darlei.worlds.objects.BOX`), after the creature. At every reset the box and its
goal are drawn from the world's seeded stream, batched: the box a whole number of metres
{15 ... 24} ahead of the spawn point, the goal as far again ahead of the box (DERL's
FORWARD_PLACEMENT_DIST), both capped at 6 m before the corridor's far end (DERL's buffer), and
each at a y on a 0.1 m grid within half the corridor's half-width of its centre line (DERL: 10 m
of 20). One box and one goal, always 15 m or more apart, cannot overlap, so no placement fails
(DERL's failed placement gave None and crashed, rough edge R7). The box starts level, 0.1 m
above the highest ground under its footprint (DERL's drop), at rest.

Reward: DERL's reach-then-push (`darlei.worlds.objects.reach_push`, margin 0.75 m) replaces the
paper's progress term; the other terms of the paper's reward stay. Observation: the paper's
columns, the height map (decision R2, docs/worlds.md: DERL's code gave its MVT agents none),
then the 12-entry object vector (box, box velocity, box spin, goal; torso frame).
"""

from __future__ import annotations

import math

import mujoco
import torch

from darlei.config import TaskConfig
from darlei.seeding import derive_seed
from darlei.worlds.base import Frame, draw_uniform
from darlei.worlds.objects import (
    BOX,
    OBJECT_NQ,
    OBJECT_NV,
    OBJECT_OBS,
    Pushing,
    add_object,
    add_touch_sensors,
    resting,
)
from darlei.worlds.variable import VariableWorld, height_map_size

AHEAD = (15, 24)
"""Whole metres of the box ahead of the spawn point, and of the goal ahead of the box (DERL's)."""
END_BUFFER = 6.0
"""Neither lies closer than this (m) to the corridor's far end (DERL's 2 x 3 m)."""
LATERAL = 0.5
"""Box and goal lie within this fraction of the corridor's half-width of its centre line."""
MARGIN = 0.75
"""DERL's MVT success margin (m): reaching the box, and the box at its goal."""
DROP = 0.1
"""Height (m) above the ground under its footprint from which the box starts (DERL's)."""


def obs_size(cfg: TaskConfig) -> int:
    """Entries after the paper's: the height map and the object vector."""
    return height_map_size(cfg.world_options) + OBJECT_OBS


class ManipulationWorld(VariableWorld):
    """Variable terrain, a box and a goal per env (module docstring)."""

    name = "manipulation"
    object_nq, object_nv = OBJECT_NQ, OBJECT_NV

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        super().__init__(cfg, seed, device)
        self.obs_size = self.map_size + OBJECT_OBS
        self.push = Pushing(BOX, MARGIN)
        # box and goal placements: a stream apart from the tiles' and the reset noise's
        self._place_gen = torch.Generator(device="cpu")
        self._place_gen.manual_seed(derive_seed(seed, "world", "objects"))

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel | None = None) -> None:
        super().add_to(spec)
        assert agent is not None
        add_object(spec, self.push.obj, name="box")
        self.extra_sensors = add_touch_sensors(spec, agent)

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        super().bind(num_envs, dt, reach, device)
        self.push.bind(num_envs, dt, device)

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        super().place(ids, qpos, origins, targets)
        n, gen, d = ids.numel(), self._place_gen, self.dims
        far = d.length - d.start_flat - END_BUFFER
        lateral = LATERAL * d.width / 2.0
        box_x = draw_uniform(gen, n, AHEAD[0], AHEAD[1], 1.0).clamp_max(far)
        goal_x = (box_x + draw_uniform(gen, n, AHEAD[0], AHEAD[1], 1.0)).clamp_max(far)
        box_y = draw_uniform(gen, n, -lateral, lateral, 0.1)
        goal_y = draw_uniform(gen, n, -lateral, lateral, 0.1)
        o, half = origins[ids], self.push.obj.half
        box_xy = o + torch.stack((box_x, box_y), -1).to(o.device)
        goal_xy = o + torch.stack((goal_x, goal_y), -1).to(o.device)
        under = self.grid.max_over(box_xy, half * math.sqrt(2.0)).to(torch.float64)
        box = torch.cat((box_xy, (under.clamp_min(0.0) + half + DROP).unsqueeze(-1)), -1)
        self.push.goals[ids] = torch.cat((goal_xy, (self.ground(goal_xy) + half)[:, None]), -1)
        self.push.start_pos[ids] = box
        return resting(box)

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        self.push.start(frame, ids)

    def observe(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor:
        obj = self.push.vector(frame)
        if not self.map_size:
            return obj
        return torch.cat((self.observe_map(frame, rows), obj), -1)

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        self.push.reward(frame, terms, self.cfg.progress_weight)

"""DERL's manipulate-ball task: push a heavy ball to a goal in a walled 30 x 30 m yard.

Flat ground with DERL's four walls around x in [-2, 28] m, y in [-15, 15] m of the start point
(0.5 m thick, 2 m above the floor). The ball is DERL's: radius 0.2 m, density 600 (about
20 kg), condim 6, friction (0.7, 0.005, 0.005), solref (-10000, -30), priority 1; a free body
after the creature. At every reset, from the world's seeded stream, batched: the ball at a whole
number of metres x in {15 ... 21}, y on a 0.1 m grid in [-4.8, 4.7]; the goal at x = 21.5 m,
y in [-4.5, 4.4]. DERL drew the ball 15-24 m ahead and the goal 15-24 m beyond it, both capped
at the yard's far buffer (rough edge R7), so its goal was always at 21.5 m and its ball at the
cap, 21.8 m, 30 % of the time; here the goal keeps DERL's effective 21.5 m and the ball's x is
uniform over the whole metres below it. Reward: reach-then-push (darlei.worlds.objects), the
reach distance to the ball's centre, margin 0.5 m (DERL's); observation: the object vector.
"""

from __future__ import annotations

import mujoco
import torch

from darlei.config import TaskConfig
from darlei.seeding import derive_seed
from darlei.worlds.base import Frame, World, add_walls, draw_uniform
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

BALL = ObjectSpec("ball", 0.2, density=600.0, condim=6, friction=(0.7, 0.005, 0.005),
                  solref=(-10000.0, -30.0), priority=1)
YARD_X, YARD_Y = (-2.0, 28.0), 15.0
"""The walls' inner faces (m from the start point)."""
BALL_X = (15.0, 21.0)
BALL_Y = (-4.8, 4.7)
GOAL_X = 21.5
GOAL_Y = (-4.5, 4.4)
MARGIN = 0.5


class ManipulateBallWorld(World):
    """The yard, the ball and its goal (module docstring)."""

    name = "manipulate_ball"
    object_nq, object_nv = OBJECT_NQ, OBJECT_NV
    obs_size = OBJECT_OBS

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        self.cfg = cfg
        self.push = Pushing(BALL, MARGIN)
        self._gen = torch.Generator(device="cpu")
        self._gen.manual_seed(derive_seed(seed, "world", "objects"))

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        add_walls(spec, YARD_X, YARD_Y)
        add_object(spec, BALL, name="ball")
        self.extra_sensors = add_touch_sensors(spec, agent)

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        self.push.bind(num_envs, dt, device)

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        n, gen, o = ids.numel(), self._gen, origins[ids]
        qpos[:, 0:2] += o
        ball = torch.stack((draw_uniform(gen, n, *BALL_X, 1.0), draw_uniform(gen, n, *BALL_Y, 0.1),
                            torch.full((n,), BALL.half, dtype=torch.float64)), -1).to(o.device)
        ball[:, 0:2] += o
        goal = torch.stack((torch.full((n,), GOAL_X, dtype=torch.float64),
                            draw_uniform(gen, n, *GOAL_Y, 0.1),
                            torch.full((n,), BALL.half, dtype=torch.float64)), -1).to(o.device)
        goal[:, 0:2] += o
        self.push.goals[ids] = goal
        self.push.start_pos[ids] = ball
        return resting(ball)

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        self.push.start(frame, ids)

    def observe(self, frame: Frame, rows: torch.Tensor | None) -> torch.Tensor:
        return self.push.vector(frame)

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        self.push.reward(frame, terms, self.cfg.progress_weight)

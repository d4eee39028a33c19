"""DERL's exploration task: visit as many 1 m x 1 m cells of a 100 x 100 m arena as possible.

The creature starts at the centre (the env's origin) of the arena, flat ground inside DERL's
four walls. Each step pays the exploration bonus for every cell its torso enters for the first
time in the episode (DERL's +1 per cell, on darlei's scale: 0.01 m of progress paid at 1/dt per
metre, docs/worlds.md); the arena's cells are cleared at every reset.
There is no direction to go: the paper's progress and heading terms are 0 (DERL's forward
weight 0). No observation entries are added (DERL's: proprioception only).
"""

from __future__ import annotations

import mujoco
import torch

from darlei.config import TaskConfig
from darlei.worlds.base import Frame, World, add_walls

CELLS = 100
"""Cells per side of the arena (1 m each; DERL's)."""
CELL_BONUS_METRES = 0.01
"""DERL's +1 per new cell at its 100 per metre, in metres of progress."""


class ExplorationWorld(World):
    """A 100 x 100 grid of 1 m cells per env, cleared at reset (module docstring)."""

    name = "exploration"

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        self.cfg = cfg
        self.visited = torch.zeros(0, CELLS * CELLS, dtype=torch.bool)
        self._bonus = 0.0

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        add_walls(spec, (-CELLS / 2.0, CELLS / 2.0), CELLS / 2.0)  # DERL's arena walls

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        self.visited = torch.zeros(num_envs, CELLS * CELLS, dtype=torch.bool, device=device)
        """(N, 100 x 100) cells visited this episode (row-major: y outer, x inner)."""
        self._bonus = CELL_BONUS_METRES / dt

    def place(self, ids: torch.Tensor, qpos: torch.Tensor, origins: torch.Tensor,
              targets: torch.Tensor) -> None:
        qpos[:, 0:2] += origins[ids]
        return None

    def cells(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor]:
        """((N,) cell index of each torso, (N,) bool inside the arena)."""
        rel = frame.qpos[:, 0:2] - frame.origins + CELLS / 2.0
        ij = torch.floor(rel).to(torch.int64)
        inside = ((ij >= 0) & (ij < CELLS)).all(-1)
        return ij[:, 1].clamp(0, CELLS - 1) * CELLS + ij[:, 0].clamp(0, CELLS - 1), inside

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        self.visited[ids] = False
        cell, inside = self.cells(frame)
        self.visited[ids, cell[ids]] = inside[ids]  # the start cell is not paid

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        cell, inside = self.cells(frame)
        rows = torch.arange(cell.numel(), device=cell.device)
        new = inside & ~self.visited[rows, cell]
        self.visited[rows, cell] |= inside
        f = frame.progress.dtype
        terms["progress"] = torch.zeros_like(frame.progress)
        terms["heading"] = torch.zeros_like(frame.progress)
        terms["explore"] = new.to(f) * self._bonus

    def visited_count(self) -> torch.Tensor:
        """(N,) cells visited this episode (DERL's metric)."""
        return self.visited.sum(-1)

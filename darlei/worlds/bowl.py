"""DERL's escape-bowl task: climb out of a bumpy 100 m bowl.

Each bowl is a 100 x 100 m height grid (0.1 m cells, the variable world's machinery: one hfield,
tiles side by side, spawn lifted above the ground, falls above the ground, height map): a ring
profile 1/2 - 1/2 cos(2 pi rho), rho the distance from the centre over 50 m clipped to
[0.04, 1] (0 at the centre, highest 25 m out, 0 again at 50 m), times bumps drawn uniformly from
[0.15, 1] on a 2 m grid and interpolated bicubically (kept within that range), times 1.3 m (DERL's). DERL drew a new bowl
every episode; here `min(task.escape_bowl.terrain_instances, MAX_BOWLS)` bowls are drawn once from the terrain
seed and each reset lands on one at random. The creature starts at the centre.

Reward: the speed away from the centre, (r after - r before) / dt (DERL paid the distance itself,
r after - r before, rough edge R4), instead of the paper's progress term, and no heading term;
reaching 42 m from the centre (DERL's SIZE - 8 m) pays the escape bonus (DERL's +100, on darlei's
scale 1 m of progress) and ends the episode (terminated: nothing follows).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from darlei.config import TaskConfig
from darlei.seeding import derive_seed
from darlei.worlds.base import Frame
from darlei.worlds.options import VariableConfig
from darlei.worlds.terrain import CELL, Corridor, Segment, grid_shape
from darlei.worlds.variable import Dims, VariableWorld, terrain_seed

SIZE = 100.0
"""Side (m) of a bowl (DERL's)."""
HEIGHT = 1.3
"""DERL's BOWL_MAX_Z (m)."""
BUMP_CELLS = 50
BUMP_RANGE = (0.15, 1.0)
ESCAPE_RADIUS = 42.0
"""Distance (m) from the centre that counts as out of the bowl (DERL's SIZE/2 - 8)."""
ESCAPE_BONUS_METRES = 1.0
"""DERL's +100 at its 100 per metre, in metres of progress."""
MAX_BOWLS = 4
"""At most this many bowls per task (each is 1001 x 1001 samples, 4 MB)."""


def bowl(gen: np.random.Generator) -> Corridor:
    """One bowl (module docstring); its centre at the grid's centre."""
    rows, cols = grid_shape(SIZE, SIZE)
    c = (np.arange(cols) - (cols - 1) / 2) * CELL
    r = np.hypot(c[None, :], c[:, None])
    rho = np.clip(r / (SIZE / 2), 0.04, 1.0)
    ring = 0.5 - 0.5 * np.cos(2 * math.pi * rho)
    bumps = gen.uniform(*BUMP_RANGE, size=(BUMP_CELLS, BUMP_CELLS))
    zoom = torch.nn.functional.interpolate(torch.as_tensor(bumps)[None, None], size=(rows, cols),
                                           mode="bicubic", align_corners=True)[0, 0].numpy()
    zoom = np.clip(zoom, *BUMP_RANGE)  # the cubic's overshoot kept within the drawn range
    heights = (ring * zoom * HEIGHT).astype(np.float32)
    return Corridor(heights, (Segment("bowl", 0.0, SIZE),))


def bowl_count(cfg: VariableConfig) -> int:
    """Bowls of a task."""
    return min(cfg.terrain_instances, MAX_BOWLS)


class EscapeBowlWorld(VariableWorld):
    """Bowls side by side, envs at their centres (module docstring)."""

    name = "escape_bowl"

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        opts = cfg.world_options
        n = bowl_count(opts)
        bowls = []
        for i in range(n):  # bumps are drawn from a continuum: instances never repeat
            bowls.append(bowl(np.random.default_rng(
                derive_seed(terrain_seed(opts, seed), "world", "bowl", i, 0))))
        super().__init__(cfg, seed, device, corridors=bowls,
                         dims=Dims(SIZE, SIZE, SIZE / 2, n))
        self._r = torch.zeros(0, dtype=torch.float64)

    def bind(self, num_envs: int, dt: float, reach: float, device: torch.device) -> None:
        super().bind(num_envs, dt, reach, device)
        self._r = torch.zeros(num_envs, dtype=torch.float64, device=device)
        self._dt, self._bonus = dt, ESCAPE_BONUS_METRES / dt

    def radius(self, frame: Frame) -> torch.Tensor:
        """(N,) horizontal distance of each torso from its bowl's centre."""
        return torch.linalg.vector_norm(frame.qpos[:, 0:2] - frame.origins, dim=-1)

    def start(self, frame: Frame, ids: torch.Tensor) -> None:
        self._r[ids] = self.radius(frame)[ids]

    def reward(self, frame: Frame, terms: dict[str, torch.Tensor]) -> None:
        r = self.radius(frame)
        terms["progress"] = self.cfg.progress_weight * (r - self._r) / self._dt
        terms["heading"] = torch.zeros_like(r)
        terms["escape"] = (r >= ESCAPE_RADIUS).to(r.dtype) * self._bonus
        self._r = r

    def ends(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.radius(frame) >= ESCAPE_RADIUS
        return out, torch.zeros_like(out)

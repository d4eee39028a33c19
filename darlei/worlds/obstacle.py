"""DERL's obstacle task: walk along +x through a corridor scattered with 4 m tall blocks.

The blocks are raised cells of the terrain's height grid (`darlei.worlds.variable`: one hfield,
`task.<world>.terrain_instances` corridors drawn once from the terrain seed, envs spawned on one at random,
the same edges, height map and fall test), not static boxes: DERL's boxes floated 0.1 m above
its floor and its map drew them 2 m tall (rough edge R8); here the surface the creature collides
with, the height map and the fall test are one grid. Each block has half-extents l, w in
{0.5, 1.0, ... 3.0} m (DERL's) and lies wholly in x in [7, end - 10] m of the corridor (DERL's
7 m start and 10 m end buffers) and within its width, not overlapping an earlier block (10
tries, then the block is left out: DERL's failed placement crashed its build). The count keeps
DERL's density, 50 blocks in 130 x 60 m. The reward is the flat task's (speed towards +x).
"""

from __future__ import annotations

import numpy as np
import torch

from darlei.config import TaskConfig
from darlei.worlds.options import VariableConfig
from darlei.worlds.terrain import CELL, Corridor, Segment, grid_shape
from darlei.worlds.variable import VariableWorld, draw_corridors, terrain_seed

BLOCK_HEIGHT = 4.0
"""Height (m) of a block (DERL's half-height 2)."""
BLOCK_HALF_SIZES = tuple(0.5 * i for i in range(1, 7))
"""Half-extents (m) a block's side may have (DERL's 0.5 ... 3.0)."""
START_BUFFER, END_BUFFER = 7.0, 10.0
"""No block within 7 m ahead of the spawn point nor 10 m of the corridor's far end (DERL's)."""
DENSITY = 50 / (130.0 * 60.0)
"""Blocks per square metre of the placement area (DERL's 50 in 130 x 60 m)."""
TRIES = 10


def block_count(cfg: VariableConfig) -> int:
    """Blocks per corridor: DERL's density over the placement area, at least one."""
    length = cfg.terrain_length - cfg.terrain_start_flat - START_BUFFER - END_BUFFER
    return max(1, int(round(DENSITY * max(length, 0.0) * cfg.terrain_width)))


def obstacle_corridor(gen: np.random.Generator, cfg: VariableConfig) -> Corridor:
    """One corridor of blocks (module docstring); x from the back edge, y from the -y side."""
    rows, cols = grid_shape(cfg.terrain_length, cfg.terrain_width)
    heights = np.zeros((rows, cols), dtype=np.float32)
    lo_x = cfg.terrain_start_flat + START_BUFFER
    hi_x = cfg.terrain_length - END_BUFFER
    placed: list[tuple[float, float, float, float]] = []
    segments = [Segment("start", 0.0, 2.0 * cfg.terrain_start_flat)]
    for _ in range(block_count(cfg)):
        for _ in range(TRIES):
            hl, hw = (float(gen.choice(BLOCK_HALF_SIZES)) for _ in range(2))
            if hi_x - lo_x <= 2 * hl or cfg.terrain_width <= 2 * hw:
                continue
            x = float(gen.uniform(lo_x + hl, hi_x - hl))
            y = float(gen.uniform(hw, cfg.terrain_width - hw))
            box = (x - hl, x + hl, y - hw, y + hw)
            if all(box[1] <= b[0] or box[0] >= b[1] or box[3] <= b[2] or box[2] >= b[3]
                   for b in placed):
                placed.append(box)
                break
    for x0, x1, y0, y1 in placed:
        c0, c1 = int(np.ceil(x0 / CELL - 1e-9)), int(np.floor(x1 / CELL + 1e-9))
        r0, r1 = int(np.ceil(y0 / CELL - 1e-9)), int(np.floor(y1 / CELL + 1e-9))
        heights[r0:r1 + 1, c0:c1 + 1] = BLOCK_HEIGHT
        segments.append(Segment("block", x0, x1))
    return Corridor(heights, tuple(sorted(segments, key=lambda s: s.start)))


class ObstacleWorld(VariableWorld):
    """The variable world's machinery with corridors of blocks instead of hills, steps, rubble."""

    name = "obstacle"

    def __init__(self, cfg: TaskConfig, seed: int, device: torch.device) -> None:
        opts = cfg.world_options
        corridors = draw_corridors(opts, terrain_seed(opts, seed),
                                   draw=lambda g: obstacle_corridor(g, opts),
                                   stream="obstacle")
        super().__init__(cfg, seed, device, corridors=corridors)

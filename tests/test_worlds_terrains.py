"""The obstacle corridors and the escape bowls: their grids, and the bowl's reward and escape."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.worlds import bowl as bowl_world
from darlei.worlds import obstacle
from darlei.worlds.terrain import CELL
from tests.worlds_support import task_cfg

XML = quadruped_xml()


def test_obstacle_blocks_keep_derls_sizes_buffers_and_density():
    cfg = task_cfg(world="obstacle", terrain_length=60, terrain_width=20).world_options
    assert obstacle.block_count(cfg) == round(50 * 40 * 20 / (130 * 60))
    seen = 0
    for seed in range(20):
        c = obstacle.obstacle_corridor(np.random.default_rng(seed), cfg)
        blocks = [s for s in c.segments if s.kind == "block"]
        seen += len(blocks)
        h = c.heights
        assert set(np.unique(h).tolist()) <= {0.0, obstacle.BLOCK_HEIGHT}
        cols = np.flatnonzero(h.max(0) > 0) * CELL
        assert cols.min() >= cfg.terrain_start_flat + obstacle.START_BUFFER - 1e-6
        assert cols.max() <= cfg.terrain_length - obstacle.END_BUFFER + 1e-6
        for s in blocks:
            assert min(abs((s.end - s.start) / 2 - h) for h in obstacle.BLOCK_HALF_SIZES) < 1e-9
    assert seen >= 0.8 * 20 * obstacle.block_count(cfg)  # few left out for lack of room


def test_obstacle_task_stands_on_the_blocks_ground_and_sees_them():
    task = LocomotionTask(XML, task_cfg(num_envs=2, world="obstacle", terrain_instances=2),
                          seed=0)
    obs = task.reset()
    world = task.world
    cor = world.corridors[int(world.tiles[0])]
    block = next(s for s in cor.segments if s.kind == "block")
    row = int(np.flatnonzero(cor.heights[:, int(round((block.start + block.end) / 2 / CELL))])[0])
    x = (block.start + block.end) / 2 - task.cfg.world_options.terrain_start_flat
    y = world.layout.y0 + int(world.tiles[0]) * world.layout.pitch + row * CELL + 0.05
    xy = torch.tensor([[task.origins[0, 0].item() + x, y]], dtype=torch.float64)
    assert world.ground(xy).item() == pytest.approx(obstacle.BLOCK_HEIGHT)
    assert obs.shape[1] == 44 + 209 and torch.isfinite(obs).all()
    task.close()


def test_bowls_are_rings_of_bumps_and_follow_the_seed():
    b = bowl_world.bowl(np.random.default_rng(0)).heights
    assert b.shape == (1001, 1001)
    mid = 500
    assert b[mid, mid] <= 0.021 + 1e-6 and b.min() >= 0
    assert b.max() <= bowl_world.HEIGHT * 1.1
    ring = b[mid, mid:]  # along +x from the centre
    assert 200 <= int(np.argmax(ring)) <= 300  # highest about 25 m out
    assert not np.array_equal(b, bowl_world.bowl(np.random.default_rng(1)).heights)
    task = LocomotionTask(XML, task_cfg(num_envs=2, world="escape_bowl", terrain_instances=8),
                          seed=0)
    assert task.world.dims.instances == bowl_world.MAX_BOWLS
    task.close()


def test_escape_bowl_pays_radial_speed_and_ends_on_escape():
    task = LocomotionTask(XML, task_cfg(num_envs=2, world="escape_bowl", terrain_instances=1),
                          seed=0)
    task.reset()
    assert torch.allclose(task._qpos[:, 0:2], task.origins, atol=0.01)  # at the centre
    q = task._qpos.clone()
    q[0, 0] = task.origins[0, 0] + bowl_world.ESCAPE_RADIUS + 0.5
    q[0, 2] = task.world.ground(q[[0], 0:2]).item() + 0.4
    v = torch.zeros_like(task._qvel)
    v[1, 1] = 1.0  # sideways out of the centre: radial speed
    task.physics.set_state(torch.arange(2), q, v)
    _, reward, term, trunc, info = task.step(torch.zeros(2, task.act_dim))
    t = info["terms"]
    assert term.tolist() == [True, False] and not trunc.any()
    assert t["escape"].tolist() == [1.0 / task.dt, 0.0]
    assert t["progress"][1].item() > 0.3 and t["heading"].abs().max().item() == 0.0
    task.close()

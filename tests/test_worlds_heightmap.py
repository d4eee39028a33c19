"""The height map and ground heights read the surface MuJoCo collides with (rays, mj_ray)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.worlds.heightmap import FLOOR, map_points, side_offsets
from tests.worlds_support import task_cfg

DERL_X = [-10, -6, -5, -3, -2, -1, *range(14), 15, 16, 17, 18, 20, 22, 24, 28, 32, 40]
DERL_Y_LEFT = [*range(1, 14), 15, 16, 17, 18, 20, 22, 24, 28, 32, 40]


@pytest.fixture(scope="module")
def task() -> LocomotionTask:
    t = LocomotionTask(quadruped_xml(), task_cfg(num_envs=16, world="variable",
                                                   terrain_instances=8,
                                                   height_map_resolution=1.0), seed=2)
    t.reset()
    yield t
    t.close()


def ray_data(model: mujoco.MjModel) -> mujoco.MjData:
    """The world with its creature lifted far above the rays' start, so rays meet the terrain."""
    data = mujoco.MjData(model)
    data.qpos[2] = 500.0
    mujoco.mj_forward(model, data)
    return data


def ray_height(model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float) -> float:
    """Height of what a ray cast straight down from 50 m meets at (x, y)."""
    gid = np.zeros(1, np.int32)
    top = 50.0
    dist = mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None,
                         1, -1, gid)
    assert dist >= 0, "the floor plane is everywhere"
    return top - dist


def test_derl_grid_is_30_by_47_with_derls_offsets():
    assert side_offsets(40).tolist() == [0, *DERL_Y_LEFT]
    xs, ys = map_points((1.0, 4.0, 4.0, 4.0), 1.0, 0.1)
    assert np.round(xs * 10).astype(int).tolist() == DERL_X
    assert np.round(ys * 10).astype(int).tolist() == [-v for v in DERL_Y_LEFT[::-1]] + [0] \
        + DERL_Y_LEFT
    assert len(xs) * len(ys) == 1410
    coarse = map_points((1.0, 4.0, 4.0, 4.0), 0.25, 0.1)
    assert (len(coarse[0]), len(coarse[1])) == (11, 19)  # the default: 209 points


def test_surface_matches_mj_ray_everywhere_including_rubble_and_outside(task):
    # the ground is the higher of the floor plane and the hfield (whose flat samples lie just
    # below the plane), on the corridors and beyond them
    model = task.arena.model
    data = ray_data(model)
    world = task.world
    lay = world.layout
    rng = np.random.default_rng(0)
    span_y = world.grid.rows * 0.1
    pts = np.stack((rng.uniform(lay.x0 - 1, lay.x0 + lay.cols * 0.1 + 1, 3000),
                    rng.uniform(lay.y0 - 1, lay.y0 + span_y + 1, 3000)), -1)
    ours = world.ground(torch.as_tensor(pts)).numpy()
    rays = np.array([ray_height(model, data, x, y) for x, y in pts])
    np.testing.assert_allclose(ours, rays, atol=2e-5)
    outside = (pts[:, 0] < lay.x0) | (pts[:, 0] > lay.x0 + (lay.cols - 1) * 0.1) \
        | (pts[:, 1] < lay.y0) | (pts[:, 1] > lay.y0 + span_y - 0.1)
    assert outside.sum() > 50 and np.all(ours[outside] == FLOOR)
    assert (ours > 0.1).sum() > 500  # and much of it on obstacles
    # the terrain varies in y somewhere (rubble), so a y-mirror (DERL's R1) would show up here
    assert any(not np.all(c.heights == c.heights[:1]) for c in world.corridors)


def test_height_map_reads_the_rays_at_its_turned_sample_points(task):
    # turn every torso to a random heading and move it a little, then compare each height-map
    # entry with the ray cast at that sample point, relative to the ray under the torso
    gen = torch.Generator().manual_seed(1)
    n = task.num_envs
    yaw = (torch.rand(n, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi
    q = task._qpos.clone()
    q[:, 0] += torch.rand(n, generator=gen, dtype=torch.float64) * 40.0
    q[:, 3:7] = torch.stack((torch.cos(yaw / 2), 0 * yaw, 0 * yaw, torch.sin(yaw / 2)), -1)
    task.physics.set_state(torch.arange(n), q, torch.zeros_like(task._qvel))
    task._read_state()
    obs = task._observe()[0]
    hmap = obs[:, task.obs_dim - task.world.obs_size:]
    assert hmap.shape == (n, 1410)
    model = task.arena.model
    data = ray_data(model)
    pts = task.world.height_map.points.numpy()
    for e in range(0, n, 3):
        x, y, c, s = float(q[e, 0]), float(q[e, 1]), math.cos(yaw[e]), math.sin(yaw[e])
        under = ray_height(model, data, x, y)
        assert obs[e, 0].item() == pytest.approx(float(q[e, 2]) - under, abs=1e-4)
        for p in range(0, pts.shape[0], 7):
            px, py = pts[p]
            want = ray_height(model, data, x + c * px - s * py, y + s * px + c * py)
            assert hmap[e, p].item() == pytest.approx(want - under, abs=1e-4), (e, p)
    # a map that is not constant: the terrain ahead varies
    assert hmap.std() > 0.05

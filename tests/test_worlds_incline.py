"""The incline tasks: the tilted floor, the pitched spawn, falls above the slope, the box."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.worlds.incline import (
    ANGLE_DEG,
    BOX_AHEAD,
    FALL_FRACTION,
    GOAL_AHEAD,
    HALF_WIDTH,
    PUSH_BOX,
)
from tests.worlds_support import task_cfg

XML = quadruped_xml()
TAN = math.tan(math.radians(ANGLE_DEG))


def make(world: str, n: int = 3, **kw) -> LocomotionTask:
    return LocomotionTask(XML, task_cfg(num_envs=n, world=world, **kw), seed=0)


def test_the_floor_rises_towards_plus_x_and_the_ground_reads_it():
    task = make("incline")
    m = task.arena.model
    data = mujoco.MjData(m)
    data.qpos[2] = 50.0  # the creature out of the way
    mujoco.mj_forward(m, data)
    for x in (-20.0, 0.0, 15.0):
        hit = mujoco.mj_ray(m, data, np.array([x, 1.0, 30.0]), np.array([0.0, 0.0, -1.0]),
                            None, 1, -1, np.zeros(1, dtype=np.int32))
        assert 30.0 - hit == pytest.approx(x * TAN, abs=1e-9)
        xy = torch.tensor([[x, 1.0]], dtype=torch.float64)
        assert task.world.ground(xy).item() == pytest.approx(x * TAN, abs=1e-12)
    task.close()


def test_the_spawn_is_pitched_with_the_slope_and_stands_on_it():
    task = make("incline")
    task.reset()
    flat = make("flat")
    flat.reset()
    q = task._qpos[0]
    # the torso's x axis points up the slope; its height above the slope is the flat one / cos
    ax = torch.tensor([1 - 2 * (q[5] ** 2 + q[6] ** 2), 2 * (q[4] * q[5] + q[3] * q[6]),
                       2 * (q[4] * q[6] - q[3] * q[5])])
    assert ax.tolist() == pytest.approx([math.cos(math.radians(10)), 0.0,
                                         math.sin(math.radians(10))], abs=0.01)
    h0 = flat._qpos[0, 2].item()
    assert task._height[0].item() == pytest.approx(h0 / math.cos(math.radians(10)), abs=0.01)
    assert task.termination_height == pytest.approx(FALL_FRACTION * task.body.reference_height)
    for _ in range(30):
        _, reward, term, _, info = task.step(torch.zeros(3, task.act_dim))
        assert not term.any()
    for t in (task, flat):
        t.close()


def test_incline_pays_the_speed_along_the_slope_and_ends_at_its_sides():
    task = make("incline")
    task.reset()
    q = task._qpos.clone()
    q[1, 1] = HALF_WIDTH - task.cfg.world_options.edge_margin + 0.1  # at a side
    q[2, 2] = q[2, 0] * TAN + 0.12  # a fall on flat ground (< 0.5 x 0.33 m), not on the slope
    task.physics.set_state(torch.arange(3), q, torch.zeros_like(task._qvel))
    task._read_state()
    task._potential = task._potential_now()
    v = torch.zeros_like(task._qvel)
    v[0, 0] = 1.0
    task.physics.set_state(torch.tensor([0]), task._qpos[[0]], v[[0]])
    _, reward, term, trunc, info = task.step(torch.zeros(3, task.act_dim))
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert reward[1].item() != task.cfg.death_cost  # leaving is not a fall
    assert 0.5 * task.body.reference_height > info["final_obs"][2, 0].item() \
        > task.termination_height
    speed = (task._qpos[0, 0] - q[0, 0]).item() / task.dt
    assert info["terms"]["progress"][0].item() == pytest.approx(
        speed / math.cos(math.radians(10)), rel=0.05)
    task.close()


def test_push_box_incline_places_the_box_on_the_slope_ahead_and_the_goal_up_it():
    task = make("push_box_incline", 2)
    obs = task.reset()
    assert task.obs_dim == 44 + 12
    box = task._obj_q[0]
    # the box lies on the slope 2.4 m ahead: its centre half a side (and a 1 cm gap) above the
    # slope's point there, along the normal, turned with the slope
    n = np.array([-math.sin(math.radians(10)), 0, math.cos(math.radians(10))])
    foot = np.array([BOX_AHEAD, 0.0, BOX_AHEAD * TAN])
    np.testing.assert_allclose(box[0:3].numpy(), foot + (PUSH_BOX.half + 0.01) * n, atol=1e-9)
    np.testing.assert_allclose(box[3:7].numpy(), task.world.quat, atol=1e-12)
    assert task.world.push.goals[0, 0].item() == pytest.approx(GOAL_AHEAD)
    assert obs[0, 44].item() == pytest.approx(BOX_AHEAD * math.cos(math.radians(10)), abs=0.2)
    for _ in range(60):  # it stays put on the slope (friction 0.7 > tan 10 degrees)
        task.step(torch.zeros(2, task.act_dim))
    assert (task._obj_q[:, 0:3] - task.world.push.start_pos).abs().max().item() < 0.02
    assert task.world.push.obj.mass == 2.0
    task.close()

"""Patrol, point navigation and exploration on scripted states: rewards, goals, terminations."""

from __future__ import annotations

import math

import pytest
import torch

from darlei.config import TaskConfig
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.worlds.base import success_bonus
from darlei.worlds.goals import NAV_GOAL_X, NAV_GOAL_Y, PATROL_HALF_LENGTH, SUCCESS_MARGIN

XML = quadruped_xml()


def make(world: str, n: int = 4, seed: int = 0, **kw) -> LocomotionTask:
    return LocomotionTask(XML, TaskConfig(num_envs=n, world=world, **kw), seed=seed)


def move(task: LocomotionTask, env: int, x: float, y: float, vx: float = 0.0) -> None:
    """Put env's torso at (x, y) (its origin's frame), keeping its height, with x velocity vx."""
    q = task._qpos[[env]].clone()
    q[0, 0:2] = task.origins[env] + torch.tensor([x, y], dtype=torch.float64)
    v = torch.zeros(1, task._nv, dtype=torch.float64)
    v[0, 0] = vx
    task.physics.set_state(torch.tensor([env]), q, v)


def test_patrol_starts_behind_its_first_goal_and_the_goal_flips_when_reached():
    task = make("patrol", 3)
    obs = task.reset()
    assert task._qpos[:, 0].tolist() == pytest.approx([-PATROL_HALF_LENGTH] * 3, abs=1e-6)
    assert torch.equal(task.targets[:, 0], torch.full((3,), PATROL_HALF_LENGTH,
                                                      dtype=torch.float64))
    # the goal vector, torso frame: 10 m ahead, the goal on the ground below the torso's height
    g = obs[:, 44:47]
    assert g[:, 0].tolist() == pytest.approx([10.0] * 3, abs=0.01)
    assert (g[:, 2] < -0.2).all()
    move(task, 0, PATROL_HALF_LENGTH - SUCCESS_MARGIN / 2, 0.0)  # reaches the +5 goal
    move(task, 1, 0.0, 0.0)  # half way, no bonus
    _, _, _, _, info = task.step(torch.zeros(3, task.act_dim))
    terms = info["terms"]
    bonus = success_bonus(task.dt)
    assert terms["success"].tolist() == [bonus, 0.0, 0.0]
    assert task.targets[:, 0].tolist() == [-PATROL_HALF_LENGTH, PATROL_HALF_LENGTH,
                                          PATROL_HALF_LENGTH]
    assert task.world.reaches.tolist() == [1, 0, 0]
    # env 0 now heads for -5: its goal vector points back (the torso faces +x)
    assert task._obs[0, 44].item() < -9.0
    # the progress paid on the reaching step is towards the goal it had (the jump is not paid)
    assert terms["progress"][0].item() > 10.0 and terms["progress"][1].item() > 10.0
    _, _, _, _, info = task.step(torch.zeros(3, task.act_dim))
    assert info["terms"]["success"][0].item() == 0.0  # paid once per reach
    assert abs(info["terms"]["progress"][0].item()) < 1.0
    task.close()


def test_point_nav_goals_follow_the_seed_and_pay_on_every_step_inside():
    a, b, c = make("point_nav", 64, seed=1), make("point_nav", 64, seed=1), \
        make("point_nav", 64, seed=2)
    for t in (a, b, c):
        t.reset()
    assert torch.equal(a.targets, b.targets) and not torch.equal(a.targets, c.targets)
    g = a.targets - a.origins
    assert g[:, 0].min() >= NAV_GOAL_X[0] - 1e-9 and g[:, 0].max() <= NAV_GOAL_X[1] + 1e-9
    assert g[:, 1].min() >= NAV_GOAL_Y[0] - 1e-9 and g[:, 1].max() <= NAV_GOAL_Y[1] + 1e-9
    assert g.unique(dim=0).shape[0] > 60  # drawn per env
    assert torch.allclose(a._qpos[:, 0:2], a.origins, atol=0.01)  # start at the centre
    before = a.targets.clone()
    a.reset()  # a new episode draws new goals
    assert not torch.equal(a.targets, before)
    task = make("point_nav", 2, seed=3)
    task.reset()
    for _ in range(2):
        gx, gy = (task.targets[0] - task.origins[0]).tolist()
        move(task, 0, gx + 0.1, gy)
        _, _, term, _, info = task.step(torch.zeros(2, task.act_dim))
        assert info["terms"]["success"].tolist() == [success_bonus(task.dt), 0.0]
        assert not term.any()  # reaching the goal does not end the episode
    for t in (a, b, c, task):
        t.close()


def test_exploration_pays_each_new_cell_once_and_no_progress():
    task = make("exploration", 2)
    task.reset()
    assert task.world.visited_count().tolist() == [1, 1]  # the start cell, not paid
    bonus = 0.01 / task.dt
    paid = []
    for x in (1.5, 1.6, 2.5, 0.2, 60.0):  # a new cell, the same, a new one, the start, outside
        move(task, 0, x, 0.3)
        _, reward, _, _, info = task.step(torch.zeros(2, task.act_dim))
        t = info["terms"]
        assert t["progress"][0].item() == 0.0 and t["heading"][0].item() == 0.0
        paid.append(t["explore"][0].item())
    assert paid == pytest.approx([bonus, 0.0, bonus, 0.0, 0.0])
    assert task.world.visited_count()[0].item() == 3
    assert math.isclose(info["terms"]["explore"][1].item(), 0.0)
    task.close()


@pytest.mark.parametrize(("world", "faces"), [
    ("point_nav", (50.0, 50.0, 50.0, 50.0)),
    ("exploration", (50.0, 50.0, 50.0, 50.0)),
    ("manipulate_ball", (28.0, 2.0, 15.0, 15.0)),
])
def test_derls_arena_walls_stand_where_its_arenas_end(world, faces):
    import mujoco
    import numpy as np

    task = make(world, 1)
    model = task.arena.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geom = np.zeros(1, dtype=np.int32)
    for (dx, dy), face in zip(((1, 0), (-1, 0), (0, 1), (0, -1)), faces, strict=True):
        # 1.8 m up: above the creature, below the walls' 2 m tops
        dist = mujoco.mj_ray(model, data, np.array([0.0, 0.0, 1.8]), np.array([dx, dy, 0.0]),
                             None, 1, -1, geom)
        assert dist == pytest.approx(face, abs=1e-6)
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geom[0])).startswith("wall/")
    task.close()

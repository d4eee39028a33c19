"""The arena: env radius, agents per world, and the inter-agent collisions switch."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
import torch

from darlei import config as cfg
from darlei.config import TaskConfig
from darlei.tasks.arena import agents_per_world, build_arena
from darlei.tasks.body import ParentContactWarning, load_task_body, quadruped_xml
from darlei.tasks.locomotion import LocomotionTask


def agent_contacts(task: LocomotionTask) -> tuple[int, int]:
    """(contacts between bodies of different agents, contacts in all) over every world."""
    model = task.arena.model
    root_of_geom = model.body_rootid[model.geom_bodyid]
    between = total = 0
    for w in range(task.arena.num_worlds):
        data = task.physics.batch.get_data(w)  # the state; contacts come from mj_forward
        mujoco.mj_forward(model, data)
        for c in data.contact[:data.ncon]:
            total += 1
            r1, r2 = root_of_geom[c.geom1], root_of_geom[c.geom2]
            between += int(r1 != 0 and r2 != 0 and r1 != r2)
    return between, total


def test_agents_per_world():
    assert agents_per_world(4096, False) == 1
    assert agents_per_world(4096, True) == 16
    assert agents_per_world(36, True) == 4
    assert agents_per_world(7, True) == 1


@pytest.mark.parametrize("collisions", [False, True])
def test_collisions_switch(collisions):
    # agents 0.5 m apart: the quadruped's legs reach 0.29 m from its centre, so neighbours overlap
    cfg = TaskConfig(num_envs=16, env_radius=0.25, collisions=collisions)
    task = LocomotionTask(quadruped_xml(), cfg, seed=0)
    task.reset()
    gen = torch.Generator().manual_seed(0)
    seen_between = seen_total = 0
    for _ in range(12):
        task.step(torch.rand(16, 8, generator=gen) * 2 - 1)
        between, total = agent_contacts(task)
        seen_between += between
        seen_total += total
    assert seen_total > 0  # feet reach the floor in every case
    if collisions:
        assert task.arena.num_worlds == 1 and task.arena.agents_per_world == 16
        assert seen_between > 0
    else:
        assert task.arena.num_worlds == 16 and task.arena.agents_per_world == 1
        assert seen_between == 0


def test_shared_world_agents_have_own_origin_target_and_reset():
    cfg = TaskConfig(num_envs=4, env_radius=2.0, collisions=True, target_distance=10.0)
    task = LocomotionTask(quadruped_xml(), cfg, seed=0)
    obs = task.reset()
    assert task.arena.agents_per_world == 4
    expected = np.array([[-2.0, -2.0], [-2.0, 2.0], [2.0, -2.0], [2.0, 2.0]])
    np.testing.assert_allclose(task.origins.numpy(), expected)
    np.testing.assert_allclose(task._qpos[:, 0:2].numpy(), expected)
    np.testing.assert_allclose(task.targets.numpy(), expected + [10.0, 0.0])
    # every agent sees the same target direction from its own origin
    torch.testing.assert_close(obs[:, 9], torch.zeros(4), atol=1e-6, rtol=0)
    torch.testing.assert_close(obs[:, 11], torch.ones(4))
    zero = torch.zeros(4, 8)
    task.step(zero)
    q = task._qpos[[1]].clone()
    q[0, 2] = 0.1
    world_q = task._qpos.clone()
    world_q[1] = q[0]
    task.physics.set_state(torch.tensor([0]), world_q.view(1, -1),
                           task._qvel.clone().view(1, -1))
    task._read_state()
    before = task._qpos.clone()
    obs, _, term, _, _ = task.step(zero)
    assert term.tolist() == [False, True, False, False]
    assert obs[1, 0].item() == pytest.approx(0.33)
    np.testing.assert_allclose(task._qpos[1, 0:2].numpy(), expected[1])
    # the others kept walking from where they were (moved by one step only)
    assert (task._qpos[[0, 2, 3], 0:3] - before[[0, 2, 3], 0:3]).abs().max() < 0.05
    assert mujoco.mj_name2id(task.arena.model, mujoco.mjtObj.mjOBJ_BODY, "agent3/torso") > 0


def test_shared_world_keeps_the_bodys_floor_friction_and_parent_filter():
    """The paper's scene (collisions on, ground friction 1.0) with parent contacts turned off:
    one floor for the block, with the body's friction, and the body's filterparent flag."""
    task = dataclasses.replace(cfg.preset("paper").task, num_envs=16, filter_parent="off")
    with pytest.warns(ParentContactWarning):  # the quadruped's legs start at their parent
        body = load_task_body(quadruped_xml(), task)
    arena = build_arena(body, task.num_envs, task.env_radius, task.collisions)
    model = arena.model
    assert arena.agents_per_world == 16
    planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    assert len(planes) == 1 and model.geom_friction[planes[0], 0] == 1.0
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    creature = model.geom_bodyid > 0
    np.testing.assert_array_equal(model.geom_friction[creature, 0], 0.7)  # limbs keep theirs

"""The box and ball worlds: placement from the seed, the reach-then-push reward (on hand-made
tensors and on scripted states of the real task), the object vector, the reach points."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.worlds import ball as ball_world
from darlei.worlds.base import success_bonus
from darlei.worlds.manipulation import AHEAD, MARGIN
from darlei.worlds.objects import box_faces, object_vector, reach_push, touch_points
from tests.worlds_support import task_cfg

XML = quadruped_xml()
DT = 1.0 / 60.0


def make(world: str, n: int = 4, seed: int = 0, **kw) -> LocomotionTask:
    kw.setdefault("terrain_instances", 4)
    return LocomotionTask(XML, task_cfg(num_envs=n, world=world, **kw), seed=seed)


def test_reach_then_push_on_hand_made_distances():
    t = lambda *v: torch.tensor(v, dtype=torch.float64)  # noqa: E731
    bonus = success_bonus(DT)
    # env 0 closes in on the box but is not there; env 1 reaches it this step; env 2 reached it
    # earlier and pushes the box towards the goal; env 3 pushes it away; env 4 holds it at the goal
    d_ao0, d_ao = t(5.0, 0.8, 0.3, 0.3, 0.3), t(4.9, 0.7, 0.3, 0.3, 0.3)
    d_og0, d_og = t(20.0, 20.0, 10.0, 10.0, 0.5), t(20.0, 19.99, 9.98, 10.02, 0.5)
    reached = torch.tensor([False, False, True, True, True])
    terms, now = reach_push(d_ao0, d_ao, d_og0, d_og, reached, DT, MARGIN, bonus)
    assert now.tolist() == [False, True, True, True, True]
    assert terms["reach"].tolist() == pytest.approx([0.1 / DT, 0.1 / DT, 0, 0, 0])
    assert terms["reach_bonus"].tolist() == [0.0, bonus, 0.0, 0.0, 0.0]  # once: the first reach
    assert terms["push"].tolist() == pytest.approx([0.0, 0.01 / DT, 0.02 / DT, -0.02 / DT, 0.0])
    assert terms["goal_bonus"].tolist() == [0.0, 0.0, 0.0, 0.0, bonus]  # every step at the goal
    # before the box was reached, moving it earns nothing
    terms, _ = reach_push(t(5.0), t(5.0), t(20.0), t(19.0), torch.tensor([False]), DT, MARGIN,
                          bonus)
    assert terms["push"].item() == 0.0


def test_box_faces_and_the_object_vector_turn_with_their_frames():
    q = torch.zeros(1, 7, dtype=torch.float64)
    q[0, 0:3] = torch.tensor([1.0, 2.0, 0.5])
    q[0, 3:7] = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])  # 90 deg yaw
    faces = box_faces(q, 0.2)[0]
    assert faces[0].tolist() == pytest.approx([1.0, 2.2, 0.5])  # local +x is world +y
    assert faces[4].tolist() == pytest.approx([1.2, 2.0, 0.5])  # local -y is world +x
    torso = torch.zeros(1, 13, dtype=torch.float64)
    torso[0, 3] = 1.0
    torso_v = torch.zeros(1, 12, dtype=torch.float64)
    torso_v[0, 0] = 0.5
    obj_v = torch.zeros(1, 6, dtype=torch.float64)
    obj_v[0, 0] = 2.0
    obj_v[0, 3] = 1.0  # spin about the box's own x axis: the world's +y (rough edge R9 fixed)
    goal = torch.tensor([[4.0, 0.0, 0.2]], dtype=torch.float64)
    vec = object_vector(torso, torso_v, q, obj_v, goal)[0]
    assert vec.tolist() == pytest.approx([1, 2, 0.5, 1.5, 0, 0, 0, 1, 0, 4, 0, 0.2], abs=1e-6)


def test_reach_points_are_the_ends_and_middles_of_the_capsules():
    task = make("manipulation", 1)
    task.reset()
    m, agent = task.arena.model, task.arena.agent_model
    points = touch_points(agent)
    assert task.world.extra_sensors == 3 * len(points)
    data = mujoco.MjData(m)
    data.qpos[:] = task.physics.qpos[0].numpy()
    mujoco.mj_forward(m, data)
    sensed = data.sensordata[-3 * len(points):].reshape(-1, 3)
    capsules = np.flatnonzero(agent.geom_type == int(mujoco.mjtGeom.mjGEOM_CAPSULE))
    g = m.geom(agent.geom(int(capsules[-1])).name).id  # a shin: its far end is a foot
    axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
    ends = np.stack((data.geom_xpos[g] - axis, data.geom_xpos[g] + axis))
    assert min(np.linalg.norm(sensed - ends[0], axis=1)) < 1e-9
    assert min(np.linalg.norm(sensed - ends[1], axis=1)) < 1e-9
    task.close()


def test_manipulation_places_box_and_goal_from_the_seed_in_the_corridor():
    a, b, c = make("manipulation", 32, seed=1), make("manipulation", 32, seed=1), \
        make("manipulation", 32, seed=2)
    for t in (a, b, c):
        t.reset()
    assert torch.equal(a._obj_q, b._obj_q) and not torch.equal(a._obj_q, c._obj_q)
    assert torch.equal(a.world.push.goals, b.world.push.goals)
    box = a._obj_q[:, 0:2] - a.origins
    goal = a.world.push.goals[:, 0:2] - a.origins
    assert box[:, 0].min() >= AHEAD[0] and box[:, 0].max() <= AHEAD[1]
    assert torch.equal(box[:, 0], box[:, 0].round())  # whole metres, DERL's
    assert (goal[:, 0] - box[:, 0]).min() >= AHEAD[0] - 1e-9  # 15 m or more beyond the box
    far = a.cfg.world_options.terrain_length - a.cfg.world_options.terrain_start_flat - 6.0
    assert goal[:, 0].max() <= far
    lateral = 0.5 * a.cfg.world_options.terrain_width / 2
    assert box[:, 1].abs().max() <= lateral + 1e-9 and goal[:, 1].abs().max() <= lateral + 1e-9
    # the box starts level and at rest, its bottom at least DERL's 0.1 m above the ground under it
    under = a.world.grid.max_over(a._obj_q[:, 0:2], 0.2 * math.sqrt(2)).double()
    assert ((a._obj_q[:, 2] - 0.2) - under).min() >= 0.1 - 1e-6
    assert torch.equal(a._obj_q[:, 3], torch.ones(32, dtype=torch.float64))
    # the object vector follows the height map: box minus torso in the torso frame
    obs = a._obs
    k = 44 + 209
    assert obs[:, k].min() > 13.0  # the box is 15 m or more ahead of a torso facing +x
    before = a._obj_q.clone()
    a.reset()
    assert not torch.equal(a._obj_q, before)  # drawn again at every reset
    for t in (a, b, c):
        t.close()


def _next_to_box(task: LocomotionTask, away: list[bool]) -> None:
    """Put each env's torso 0.5 m behind its box (reached on the next step) and give the box
    1 m/s towards its goal, or away from it where `away`."""
    n = task.num_envs
    q, v = task._qpos.clone(), torch.zeros(n, task._nv, dtype=torch.float64)
    box, goal = task._obj_q.clone(), task.world.push.goals
    to_goal = goal[:, 0:2] - box[:, 0:2]
    to_goal = to_goal / torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
    q[:, 0:2] = box[:, 0:2] - 0.5 * to_goal
    q[:, 2] = task.world.ground(q[:, 0:2]) + 0.4
    box_v = torch.zeros(n, 6, dtype=torch.float64)
    sign = torch.tensor([-1.0 if a else 1.0 for a in away], dtype=torch.float64)
    box_v[:, 0:2] = to_goal * sign[:, None]
    box[:, 2] += 0.05
    task.physics.set_state(torch.arange(n), torch.cat((q, box), -1), torch.cat((v, box_v), -1))
    task._read_state()
    task.world.start(task._frame(), torch.arange(n))


def test_a_box_pushed_towards_its_goal_earns_the_push_reward_and_away_loses_it():
    task = make("manipulation", 2, seed=3, terrain_types=())  # flat corridors
    task.reset()
    _next_to_box(task, away=[False, True])
    _, reward, _, _, info = task.step(torch.zeros(2, task.act_dim))
    t = info["terms"]
    assert task.world.push.reached.all()
    assert t["reach_bonus"].tolist() == [success_bonus(task.dt)] * 2
    assert t["push"][0].item() > 0.5 and t["push"][1].item() < -0.5
    assert (t["progress"] == 0).all()  # reach and push replace the paper's progress term
    assert reward[0].item() > reward[1].item()
    task.close()


def test_manipulate_ball_places_a_heavy_ball_in_a_walled_yard():
    task = make("manipulate_ball", 16, seed=0)
    task.reset()
    m = task.arena.model
    ball = m.body("ball")
    assert float(m.body_mass[ball.id]) == pytest.approx(600 * 4 / 3 * math.pi * 0.2 ** 3)
    assert int(m.geom_condim[m.geom("ball").id]) == 6
    assert sum(1 for g in range(m.ngeom) if m.geom(g).name.startswith("wall/")) == 4
    rel = task._obj_q[:, 0:2] - task.origins
    assert rel[:, 0].min() >= ball_world.BALL_X[0] and rel[:, 0].max() <= ball_world.BALL_X[1]
    goal = task.world.push.goals[:, 0:2] - task.origins
    assert torch.equal(goal[:, 0], torch.full((16,), ball_world.GOAL_X, dtype=torch.float64))
    assert goal[:, 1].min() >= ball_world.GOAL_Y[0] - 1e-9
    assert goal[:, 1].max() <= ball_world.GOAL_Y[1] + 1e-9
    for _ in range(30):
        task.step(torch.zeros(16, task.act_dim))
    assert (task._obj_q[:, 0:3] - task.world.push.start_pos).abs().max().item() < 0.01
    task.close()

"""Observation layout and dimension of the locomotion task, for several creatures."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from darlei.config import MorphologyConfig, TaskConfig
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.tasks.observation import wrap_angle

BIPED = """<mujoco><worldbody>
  <body name="torso" pos="0 0 0.5"><freejoint name="root"/><geom type="sphere" size="0.1"/>
    <body name="a"><joint name="ja" axis="0 1 0" range="-30 30"/>
      <geom type="capsule" fromto="0 0 0 0.1 0 -0.35" size="0.04"/>
      <body name="a2" pos="0.1 0 -0.35"><joint name="ja2" axis="0 1 0" range="-60 0"/>
        <geom type="capsule" fromto="0 0 0 0.05 0 -0.05" size="0.03"/></body></body>
    <body name="b"><joint name="jb" axis="0 1 0" range="-45 10"/>
      <geom type="capsule" fromto="0 0 0 -0.1 0 -0.35" size="0.04"/></body>
  </body></worldbody>
  <actuator><motor joint="ja" gear="100"/><motor joint="jb" gear="100"/></actuator></mujoco>"""
"""3 hinges, 2 motors (ja2 unactuated), 2 feet (a2, b), no floor, no foot sensors."""

TRIPOD = """<mujoco><worldbody><geom name="ground" type="plane" size="5 5 .1"/>
  <body name="t" pos="0 0 0.4"><freejoint/><geom type="sphere" size="0.1"/>
    <body name="l1"><joint name="h1" axis="0 1 0" range="-30 30"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 -0.3" size="0.04"/></body>
    <body name="l2"><joint name="h2" axis="1 0 0" range="-30 30"/>
      <geom type="capsule" fromto="0 0 0 -0.1 0.17 -0.3" size="0.04"/></body>
    <body name="l3"><joint name="h3" axis="1 0 0" range="-30 30"/>
      <geom type="capsule" fromto="0 0 0 -0.1 -0.17 -0.3" size="0.04"/></body>
  </body></worldbody>
  <actuator><motor joint="h1" gear="80"/><motor joint="h2" gear="80"/>
    <motor joint="h3" gear="80"/></actuator></mujoco>"""


def small(n: int = 4, **kw) -> TaskConfig:
    return TaskConfig(num_envs=n, **kw)


def unimal_xml() -> str:
    from darlei.morphology import mjcf
    from darlei.morphology.sample import sample_genome
    from darlei.seeding import rng

    cfg = MorphologyConfig()
    return mjcf.to_xml(sample_genome(cfg, rng(3, "obs-test"), "g0"), cfg)


@pytest.mark.parametrize(("name", "motors", "feet"), [
    ("quadruped", 8, 4), ("biped", 2, 2), ("tripod", 3, 3), ("unimal", None, None)])
@pytest.mark.parametrize("full", [False, True])
def test_obs_dimension(name, motors, feet, full):
    xml = {"quadruped": quadruped_xml, "biped": lambda: BIPED, "tripod": lambda: TRIPOD,
           "unimal": unimal_xml}[name]()
    task = LocomotionTask(xml, small(full_foot_wrench=full), seed=0)
    if motors is None:  # a UNIMAL: one motor per hinge, feet = leaf limbs
        m = task.arena.agent_model
        motors, feet = m.nu, len(task.body.feet)
        assert feet >= 1 and all(f.startswith("limb/") for f in task.body.feet)
    obs = task.reset()
    assert task.act_dim == motors and task.num_feet == feet
    assert task.obs_dim == 12 + 3 * motors + (6 if full else 2) * feet == obs.shape[1]
    assert obs.dtype == torch.float32 and torch.isfinite(obs).all()
    obs, *_ = task.step(torch.zeros(4, motors))
    assert obs.shape == (4, task.obs_dim)


def _set_root(task: LocomotionTask, env: int, pos, quat, linvel, angvel, joints=None):
    q = task._init_qpos[[env]].clone()
    q[0, 0:3] = torch.tensor(pos, dtype=torch.float64)
    q[0, 3:7] = torch.tensor(quat, dtype=torch.float64)
    if joints is not None:
        q[0, task._act_qadr] = torch.tensor(joints, dtype=torch.float64)
    v = torch.zeros(1, task._nv, dtype=torch.float64)
    v[0, 0:3] = torch.tensor(linvel, dtype=torch.float64)
    v[0, 3:6] = torch.tensor(angvel, dtype=torch.float64)
    task.physics.set_state(torch.tensor([env]), q, v)
    task._read_state()


def test_obs_layout_on_a_hand_made_state():
    task = LocomotionTask(TRIPOD, small(2, target_distance=10.0), seed=0)
    task.reset()
    s = math.sqrt(0.5)  # 90 degrees about z: torso x axis points along world +y
    joints = [math.radians(30), math.radians(-30), 0.0]
    _set_root(task, 1, [0.0, 0.0, 0.35], [s, 0, 0, s], [1.0, 0.0, 0.2], [0.1, 0.2, 0.3], joints)
    obs = task._observe()[0][1]
    assert obs[0].item() == pytest.approx(0.35)
    torch.testing.assert_close(obs[1:4], torch.tensor([0.0, -1.0, 0.2], dtype=torch.float64))
    torch.testing.assert_close(obs[4:7], torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64))
    assert obs[7].item() == pytest.approx(math.pi / 2)   # yaw
    assert obs[8].item() == pytest.approx(0.0, abs=1e-12)  # roll
    assert obs[9].item() == pytest.approx(-math.pi / 2)  # target straight ahead in world +x
    assert obs[10].item() == pytest.approx(1.0)          # upright
    assert obs[11].item() == pytest.approx(0.0, abs=1e-12)  # facing sideways to the target
    torch.testing.assert_close(obs[12:15], torch.tensor([1.0, -1.0, 0.0], dtype=torch.float64))
    # roll of 30 degrees about x
    c, sn = math.cos(math.radians(15)), math.sin(math.radians(15))
    _set_root(task, 0, [0.0, 0.0, 0.35], [c, sn, 0, 0], [0, 0, 0], [0, 0, 0])
    obs = task._observe()[0][0]
    assert obs[8].item() == pytest.approx(math.radians(30))
    assert obs[10].item() == pytest.approx(math.cos(math.radians(30)))
    assert obs[11].item() == pytest.approx(1.0)


def test_joint_velocity_foot_and_action_blocks():
    cfg = small(2)
    task = LocomotionTask(quadruped_xml(), cfg, seed=1)
    task.reset()
    actions = torch.linspace(-1.5, 1.5, 16).view(2, 8)
    obs, *_ = task.step(actions)
    a, f = task.act_dim, task.num_feet
    ended = _ended(task)
    torch.testing.assert_close(obs[~ended, -a:], actions.clamp(-1, 1)[~ended])
    qvel = task._qvel[:, task._act_vadr]
    torch.testing.assert_close(obs[:, 12 + a:12 + 2 * a], (qvel * cfg.dof_velocity_scale).float())
    # foot block: |force| of each foot then |torque| of each foot, scaled, from MuJoCo's sensors
    model = task.arena.agent_model
    sens = task.physics.sensordata.numpy()
    for i, foot in enumerate(task.body.feet):
        force = sens[:, model.sensor(f"{foot}/force").adr[0]:][:, :3]
        torque = sens[:, model.sensor(f"{foot}/torque").adr[0]:][:, :3]
        np.testing.assert_allclose(obs[:, 12 + 2 * a + i].numpy(),
                                   0.1 * np.linalg.norm(force, axis=1), rtol=1e-5)
        np.testing.assert_allclose(obs[:, 12 + 2 * a + f + i].numpy(),
                                   0.1 * np.linalg.norm(torque, axis=1), rtol=1e-5)
    assert (obs[:, 12 + 2 * a:12 + 2 * a + f] > 0).any()  # standing feet carry weight


def _ended(task: LocomotionTask) -> torch.Tensor:
    return task._ep_len == 0


def test_wrap_angle():
    a = torch.tensor([0.0, math.pi, -math.pi, 3 * math.pi / 2, -3 * math.pi / 2, 7.0])
    w = wrap_angle(a)
    assert torch.all(w <= math.pi) and torch.all(w > -math.pi)
    torch.testing.assert_close(torch.cos(w), torch.cos(a))


def test_gymnasium_peer_matches_the_task():
    pytest.importorskip("gymnasium")
    from darlei.bench.gym_env import CreatureEnv

    cfg = small(1, reset_joint_noise=0.0, reset_velocity_noise=0.0)
    env = CreatureEnv(quadruped_xml(), cfg)
    o_env, _ = env.reset(seed=0)
    task = LocomotionTask(quadruped_xml(), cfg, seed=0)
    o_task = task.reset()
    np.testing.assert_allclose(o_env, o_task[0].numpy(), atol=1e-5)
    gen = np.random.default_rng(0)
    for _ in range(30):
        a = gen.uniform(-1, 1, 8).astype(np.float32)
        o_env, r_env, te_env, tr_env, _ = env.step(a)
        o_task, r_task, te_task, tr_task, _ = task.step(torch.from_numpy(a)[None])
        if te_env:
            break
        np.testing.assert_allclose(o_env, o_task[0].numpy(), atol=1e-4, rtol=1e-4)
        assert r_env == pytest.approx(r_task.item(), abs=1e-4)
        assert te_env == te_task.item() and tr_env == tr_task.item()
    env.close()


def test_gymnasium_peer_matches_the_task_from_a_noisy_start_until_it_falls():
    """Reset noise on, and a fall threshold high enough that the creature falls in a few
    steps: both sides see the same noisy start, the same rewards, and end on the same step
    with the death reward."""
    pytest.importorskip("gymnasium")
    from darlei.bench.gym_env import CreatureEnv

    cfg = small(1, reset_joint_noise=0.3, reset_velocity_noise=0.5, termination_fraction=0.93)
    task = LocomotionTask(quadruped_xml(), cfg, seed=3)
    o_task = task.reset()
    qpos, qvel = task._qpos[0].numpy().copy(), task._qvel[0].numpy().copy()
    assert np.abs(qvel).max() > 0.01  # the start really is noisy
    env = CreatureEnv(quadruped_xml(), cfg)
    env.reset(seed=0)
    env.set_state(qpos, qvel)
    env._potential = env._potential_now()
    np.testing.assert_allclose(env._obs()[0], o_task[0].numpy(), atol=1e-5)
    gen = np.random.default_rng(1)
    fell = False
    for _ in range(200):
        a = gen.uniform(-1, 1, 8).astype(np.float32)
        o_env, r_env, te_env, tr_env, _ = env.step(a)
        o_task, r_task, te_task, tr_task, info = task.step(torch.from_numpy(a)[None])
        assert r_env == pytest.approx(r_task.item(), abs=1e-4)
        assert (te_env, tr_env) == (bool(te_task.item()), bool(tr_task.item()))
        if te_env:
            assert r_env == cfg.death_cost
            np.testing.assert_allclose(o_env, info["final_obs"][0].numpy(), atol=1e-4, rtol=1e-4)
            fell = True
            break
        np.testing.assert_allclose(o_env, o_task[0].numpy(), atol=1e-4, rtol=1e-4)
    assert fell
    env.close()
    task.close()


def test_rotation_is_bit_for_bit_the_per_axis_expressions():
    # the step's gathered rotation must equal quat_axes/yaw_roll exactly (the digests depend
    # on it), for N off the vector width too (the tail of atan2 takes torch's scalar path)
    from darlei.tasks.observation import quat_axes, rotation, yaw_roll

    gen = torch.Generator().manual_seed(7)
    for n in (1, 37, 256):
        state = torch.randn(n, 11, generator=gen, dtype=torch.float64)
        q = state[:, 3:7] / torch.linalg.vector_norm(state[:, 3:7], dim=-1, keepdim=True)
        q = state[:, 3:7].copy_(q)  # a strided view, as the task passes qpos[:, 3:7]
        rot, e = rotation(q)
        ax, ay, az = quat_axes(q)
        assert torch.equal(rot, torch.stack((ax, ay, az), -1))
        yaw, roll = yaw_roll(q)
        assert torch.equal(torch.atan2(e[3], e[0]), yaw)
        assert torch.equal(torch.atan2(e[4], e[2]), roll)
        assert torch.equal(e[2], az[:, 2]) and torch.equal(e[0], ax[:, 0])


def test_consecutive_columns_are_read_as_slices():
    from darlei.tasks.locomotion import _columns

    assert _columns(np.array([7, 8, 9]), torch.device("cpu")) == slice(7, 10)
    gathered = _columns(np.array([7, 9, 8]), torch.device("cpu"))
    assert isinstance(gathered, torch.Tensor) and gathered.tolist() == [7, 9, 8]
    task = LocomotionTask(quadruped_xml(), TaskConfig(num_envs=2), seed=0)
    assert isinstance(task._act_qadr, slice) and isinstance(task._foot_cols, slice)

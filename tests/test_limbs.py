"""The network over limb tokens (ppo.network=limbs): tokens, shared batches, checkpoints,
warm starts across bodies, on real MuJoCo tasks of UNIMALs and gymnasium's ant."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from darlei import config as cfg
from darlei.contracts.job import make_job
from darlei.errors import CheckpointError, ConfigError, ModelError
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.rl.checkpoint import load_policy, save_checkpoint
from darlei.rl.inherit import warm_start
from darlei.rl.limbs import LimbsActorCritic
from darlei.rl.runner import Runner
from darlei.tasks.build import build_task
from darlei.tasks.multi import MultiBodyTask
from darlei.tasks.tokens import layout_from_xml

CONFIG = cfg.override(cfg.preset("population"),
                      ["ppo.network=limbs", "task.num_envs=16", "ppo.horizon=8",
                       "ppo.minibatch_size=64", "train.torch_threads=1", "task.nthread=1"])
BODIES = initial_pool(CONFIG.morphology, 6, 0)


def ant_xml() -> str:
    import gymnasium

    path = os.path.join(os.path.dirname(gymnasium.__file__), "envs/mujoco/assets/ant.xml")
    with open(path) as f:
        return f.read()


def xml_of(i: int) -> str:
    return to_xml(BODIES[i], CONFIG.morphology)


def task_of(xml: str, num_envs: int = 16):
    return build_task(make_job(CONFIG, 1, xml), num_envs=num_envs)


def test_tokens_read_the_observation_columns_of_each_limb() -> None:
    """Each limb token's joint positions are the task's observation of the motors on that limb,
    and its force the foot's, on a real step of a UNIMAL with two-joint limbs."""
    i = next(k for k, g in enumerate(BODIES) if g.num_joints > g.num_limbs)
    task = task_of(xml_of(i))
    try:
        lay = task.token_layouts()[0]
        obs = task.reset()
        obs, *_ = task.step(torch.rand(task.num_envs, task.act_dim) * 2 - 1)
        assert lay.obs_dim == task.obs_dim and lay.act_dim == task.act_dim
        assert sorted(lay.act_slot.tolist()) == sorted(set(lay.act_slot.tolist()))
        # every observation column is read by exactly one token feature
        used = sorted(lay.torso_cols.tolist() + [c for c in lay.limb_cols.ravel() if c >= 0])
        assert used == list(range(task.obs_dim))
        two = [r for r in lay.limb_cols if (r[:2] >= 0).all()]
        assert two, "a limb with two joints"
        model = task.arena.agent_model
        motors = [int(model.actuator_trnid[a, 0]) for a in range(model.nu)]
        for m, j in enumerate(motors):  # motor m's position column sits on its joint's limb
            limb = lay.act_slot[m] // lay.max_joints
            body = model.body(int(model.jnt_bodyid[j])).name
            assert body.endswith(lay.limb_names[limb])
            assert 12 + m in lay.limb_cols[limb]
    finally:
        task.close()


def test_gymnasium_ant_is_twelve_limb_tokens_with_welded_ones() -> None:
    lay = layout_from_xml(ant_xml())
    assert lay.num_limbs == 12 and lay.act_dim == 8 and lay.obs_dim == 12 + 3 * 8 + 2 * 4
    welded = [r for r in lay.limb_cols if (r[:6] < 0).all()]
    assert len(welded) == 4  # the four hip segments carry no joint


def test_a_body_the_network_cannot_take_is_one_line() -> None:
    xml = xml_of(0)
    with pytest.raises(ModelError, match=r"at most 1 per limb \(ppo.limbs.max_joints\)"):
        layout_from_xml(xml_of(next(k for k, g in enumerate(BODIES)
                                    if g.num_joints > g.num_limbs)), max_joints=1)
    with pytest.raises(ModelError, match=r"takes at most 1 \(ppo.limbs.max_limbs\)"):
        layout_from_xml(xml, max_limbs=1)
    with pytest.raises(ConfigError, match="ppo.limbs.heads must be a divisor"):
        cfg.override(CONFIG, ["ppo.limbs.heads=3"])


def test_one_set_of_weights_drives_every_body_and_a_shared_batch() -> None:
    """The state dict is the same for every body; in a shared batch of three bodies each body's
    rows give exactly what that body alone gives, and its padded actions are 0 with log-std 0."""
    tasks = [task_of(xml_of(k)) for k in (0, 2, 4)] + [task_of(ant_xml())]
    try:
        multi = MultiBodyTask(tasks)
        runner = Runner(multi, CONFIG.ppo, CONFIG.train, seed=3)
        runner.train(multi.num_envs * CONFIG.ppo.horizon * 2)  # two real PPO updates
        assert all(np.isfinite(runner.curve[-1][k]) for k in ("kl", "actor_loss", "entropy"))
        net = runner.net
        obs = multi.reset()
        with torch.no_grad():
            mu, log_std, value = net(net.norm_obs(obs))
        for k, task in enumerate(tasks):
            alone = LimbsActorCritic(task.token_layouts(), CONFIG.ppo, CONFIG.ppo.network_options)
            alone.load_state_dict(net.state_dict())  # body-agnostic: loads whole
            rows = multi.rows(k)
            with torch.no_grad():
                m1, l1, v1 = alone(alone.norm_obs(obs[rows, :task.obs_dim]))
            torch.testing.assert_close(m1, mu[rows, :task.act_dim], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(v1, value[rows], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(l1.expand_as(m1), log_std[rows, :task.act_dim])
            assert (mu[rows, task.act_dim:] == 0).all() and (log_std[rows, task.act_dim:] == 0).all()
    finally:
        multi.close()


def test_padded_actions_get_no_gradient() -> None:
    tasks = [task_of(xml_of(0)), task_of(xml_of(4))]
    try:
        multi = MultiBodyTask(tasks)
        net = LimbsActorCritic(multi.token_layouts(), CONFIG.ppo, CONFIG.ppo.network_options)
        mu, log_std, _ = net(net.norm_obs(multi.reset()))
        small = min(range(2), key=lambda k: tasks[k].act_dim)
        rows, width = multi.rows(small), tasks[small].act_dim
        assert width < multi.act_dim
        padded = mu[rows, width:].sum() + log_std[rows, width:].sum()
        params = [p for p in net.parameters()]
        grads = torch.autograd.grad(padded, params, allow_unused=True)
        assert all(g is None or (g == 0).all() for g in grads)
    finally:
        multi.close()


def test_checkpoint_of_a_limbs_policy_plays_and_warm_starts_another_body(tmp_path) -> None:
    task = task_of(xml_of(1))
    try:
        runner = Runner(task, CONFIG.ppo, CONFIG.train, seed=5)
        runner.train(task.num_envs * CONFIG.ppo.horizon)
        path = save_checkpoint(tmp_path / "checkpoint.pt", runner.net, CONFIG, xml_of(1),
                               env_steps=runner.env_steps, seed=5)
        obs = task.reset()
        net, config, _ = load_policy(path, obs_dim=task.obs_dim, act_dim=task.act_dim)
        assert config.ppo.network == "limbs"
        torch.testing.assert_close(net.act(obs), runner.net.act(obs))
    finally:
        task.close()
    other = task_of(ant_xml())
    try:
        start = warm_start(path.read_bytes(), ant_xml(), False, network="limbs")
        child = Runner(other, CONFIG.ppo, CONFIG.train, seed=6, initial_state=start)
        for name, value in runner.net.state_dict().items():
            torch.testing.assert_close(child.net.state_dict()[name], value)
        with pytest.raises(CheckpointError, match="holds a 'limbs' network, this training a "
                                                  "'mlp' one"):
            warm_start(path.read_bytes(), ant_xml(), False, network="mlp")
    finally:
        other.close()


def test_a_task_without_limbs_is_one_line() -> None:
    from tests.fake_task import PointMassTask

    with pytest.raises(ConfigError, match="needs a task that describes its bodies' limbs"):
        Runner(PointMassTask(num_envs=4), CONFIG.ppo, CONFIG.train, seed=0)


def test_zero_shot_measures_the_starting_policy_apart_from_the_budget() -> None:
    task = task_of(xml_of(1))
    try:
        runner = Runner(task, CONFIG.ppo, CONFIG.train, seed=5)
        zero = runner.zero_shot(100)
        assert np.isfinite(zero) and runner.zero_shot_steps == 128 and runner.env_steps == 0
        assert not runner.window_reward
        runner.train(task.num_envs * CONFIG.ppo.horizon)
        assert runner.env_steps == task.num_envs * CONFIG.ppo.horizon
    finally:
        task.close()


def test_a_vector_env_user_drives_it_with_the_limbs_network() -> None:
    """darlei.make_vec_env's task gives its token layouts: another learner's loop can build the
    network over limbs on them and act."""
    import darlei

    env = darlei.make_vec_env(None, 4)
    try:
        obs, _ = env.reset(seed=0)
        net = LimbsActorCritic(env.task.token_layouts(), CONFIG.ppo, CONFIG.ppo.network_options)
        actions = net.act(torch.as_tensor(obs, dtype=torch.float32))
        assert actions.shape == (4, env.single_action_space.shape[0])
        obs, reward, *_ = env.step(actions.numpy())
        assert np.isfinite(reward).all()
    finally:
        env.close()

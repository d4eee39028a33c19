"""The collect/update loop on the fake task: bootstrapping, fitness window, timing, results."""

import json

import pytest
import torch

from darlei import config as cfg
from darlei.rl.checkpoint import load_policy
from darlei.rl.device import cpu_name
from darlei.rl.runner import Callback, Runner
from darlei.rl.train import TrainingInterrupted, train_on_task
from tests.fake_task import PointMassTask


def small_config(**sets) -> cfg.RunConfig:
    c = cfg.override(cfg.preset("smoke"), ["ppo.horizon=8", "ppo.minibatch_size=64",
                                          "train.fitness_window=64", "train.torch_threads=1"])
    return cfg.override(c, [f"{k}={v}" for k, v in sets.items()])


class Recording(PointMassTask):
    """The fake task, remembering what step() returned."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.log = []

    def step(self, actions):
        out = super().step(actions)
        self.log.append((out[1].clone(), out[2].clone(), out[3].clone(),
                         out[4]["final_obs"].clone()))
        return out


def test_timeouts_bootstrap_with_the_final_observation():
    task = Recording(num_envs=4, seed=1, episode_length=3)
    c = small_config()
    runner = Runner(task, c.ppo, c.train, seed=0)
    runner._obs = task.reset()
    runner.collect()
    buf, gamma = runner.buf, c.ppo.gamma
    seen_timeout = False
    for t, (reward, term, trunc, final_obs) in enumerate(task.log):
        with torch.no_grad():
            v_final = runner._values(final_obs)
        expected = reward * c.ppo.reward_scale + gamma * v_final * (trunc & ~term).float()
        torch.testing.assert_close(buf.rewards[t], expected)
        torch.testing.assert_close(buf.dones[t], (term | trunc).float())
        seen_timeout |= bool(trunc.any())
    assert seen_timeout
    # with bootstrapping off the reward is only the scaled reward
    task2 = Recording(num_envs=4, seed=1, episode_length=3)
    c2 = small_config(**{"ppo.value_bootstrap": "false"})
    r2 = Runner(task2, c2.ppo, c2.train, seed=0)
    r2._obs = task2.reset()
    r2.collect()
    torch.testing.assert_close(r2.buf.rewards, torch.stack([e[0] for e in task2.log]) * 0.01)


def test_update_records_curve_fitness_and_value_statistics():
    task = PointMassTask(num_envs=8, seed=0)
    c = small_config()
    runner = Runner(task, c.ppo, c.train, seed=0)
    runner.train(8 * 8 * 3)
    assert runner.env_steps == 192 and len(runner.curve) == 3
    # the fitness window is 64 steps = 8 env-steps of 8 envs: the last rollout's rewards
    assert runner.fitness() == pytest.approx(float(runner.buf.raw_rewards.mean()), rel=1e-5)
    assert runner.net.value_norm.count.item() > 2 * 64
    assert runner.net.obs_norm.count.item() == pytest.approx(192, abs=1e-3)
    rec = runner.curve[-1]
    for key in ("env_steps", "fitness", "mean_return", "forward_speed", "lr", "kl",
                "actor_loss", "critic_loss", "sigma", "mean_episode_length"):
        assert key in rec
    t = runner.times
    assert t["sim"] > 0 and t["learn"] > 0 and t["sim"] + t["learn"] <= t["wall"]


def test_same_seed_same_parameters_other_seed_differs():
    def params(seed):
        c = small_config()
        r = Runner(PointMassTask(num_envs=8, seed=seed), c.ppo, c.train, seed=seed)
        r.train(128)
        return torch.cat([p.detach().flatten() for p in r.net.parameters()])
    a, b, other = params(3), params(3), params(4)
    assert torch.equal(a, b)
    assert not torch.equal(a, other)


def test_train_on_task_writes_outputs_and_round_trips(tmp_path):
    task = PointMassTask(num_envs=8, seed=0)
    c = small_config(**{"train.total_steps": 256})
    result = train_on_task(task, c, 0, tmp_path, xml="<mujoco/>")
    assert (tmp_path / "checkpoint.pt").is_file() and (tmp_path / "tb").is_dir()
    curve = json.loads((tmp_path / "curve.json").read_text())
    summary = json.loads((tmp_path / "result.json").read_text())
    assert len(curve) == 4 and summary["env_steps"] == 256
    assert summary["fitness"] == pytest.approx(result.fitness)
    assert summary["processor"] == result.processor == cpu_name() != ""  # the CPU kind ran it
    total = result.sim_fraction + result.learn_fraction + result.other_fraction
    assert total == pytest.approx(1.0)
    net, config, raw = load_policy(tmp_path / "checkpoint.pt", obs_dim=5, act_dim=2)
    assert config == c and raw["xml"] == "<mujoco/>" and raw["env_steps"] == 256
    obs = torch.randn(6, 5) * 3
    trained, _ = _reference(tmp_path, c)
    torch.testing.assert_close(net.act(obs), trained.act(obs))


def _reference(tmp_path, c):
    """The policy of the same seeded run, trained again in memory (determinism check)."""
    runner = Runner(PointMassTask(num_envs=8, seed=0), c.ppo, c.train, seed=0)
    runner.train(256)
    return runner.net, runner


class StopAfter(Callback):
    def __init__(self, n):
        self.n = n

    def on_update(self, runner, record):
        if runner.updates >= self.n:
            raise KeyboardInterrupt


def test_ctrl_c_saves_a_usable_checkpoint(tmp_path):
    task = PointMassTask(num_envs=8, seed=0)
    with pytest.raises(TrainingInterrupted) as info:
        train_on_task(task, small_config(**{"train.total_steps": 10_000}), 0, tmp_path,
                      callbacks=[StopAfter(2)])
    assert info.value.checkpoint == str(tmp_path / "checkpoint.pt")
    assert info.value.result.interrupted and info.value.result.env_steps == 128
    net, _, raw = load_policy(tmp_path / "checkpoint.pt")
    assert raw["env_steps"] == 128
    assert net.obs_norm.count.item() == pytest.approx(128, abs=1e-3)


@pytest.mark.slow
def test_fake_task_learns():
    """A random policy earns ~0.5-1 reward per step on the strip; pushing along +x ~5."""
    task = PointMassTask(num_envs=64, seed=0)
    c = cfg.override(cfg.preset("smoke"), ["ppo.horizon=16", "ppo.minibatch_size=1024",
                                          "train.fitness_window=2048",
                                          "train.total_steps=40000"])
    result = train_on_task(task, c, 0, None)
    assert result.curve[0]["fitness"] < 2.0
    assert result.fitness > 3.5


def test_value_statistics_follow_values_and_returns_and_no_amp_on_cpu():
    task = PointMassTask(num_envs=8, seed=2)
    c = small_config()
    runner = Runner(task, c.ppo, c.train, seed=0)
    assert runner.ppo.amp is False  # mixed precision is CUDA-only
    runner._obs = task.reset()
    runner.collect()
    both = torch.cat([runner.buf.values.flatten(), runner.buf.returns.flatten()]).double()
    runner.ppo.update(runner.buf)
    vn = runner.net.value_norm
    assert vn.mean.item() == pytest.approx(both.mean().item(), rel=1e-3, abs=1e-6)
    assert vn.var.item() == pytest.approx(both.var(unbiased=False).item(), rel=1e-3)
    # the value head is trained on normalized targets, stored values are in reward units
    v = torch.tensor([0.3])
    torch.testing.assert_close(runner.net.norm_value(runner.net.denorm_value(v)), v)


class Desynchronised(PointMassTask):
    """The fake task with the optional begin_training hook: it spreads the episode clocks."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.begun = 0

    def begin_training(self):
        self.begun += 1
        self.steps = torch.randint(0, self.episode_length, (self.num_envs,), generator=self._gen)


def test_training_calls_the_task_hook_once_after_the_first_reset():
    task = Desynchronised(num_envs=8, seed=0, episode_length=50)
    c = small_config()
    runner = Runner(task, c.ppo, c.train, seed=0)
    runner.train(64)
    assert task.begun == 1
    runner.train(128)  # continues where it stopped: no second reset, no second hook
    assert task.begun == 1 and runner.env_steps == 128


@pytest.mark.parametrize(("num_envs", "acting"), [(16, 1), (4096, 2)])
def test_small_batches_act_on_one_thread_and_the_update_keeps_the_training_threads(
        num_envs, acting):
    task = PointMassTask(num_envs=num_envs, seed=1)
    c = small_config(**{"ppo.minibatch_size": 4096})
    runner = Runner(task, c.ppo, c.train, seed=0)
    seen: list[int] = []
    runner.net.trunk.register_forward_pre_hook(lambda *_: seen.append(torch.get_num_threads()))
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        runner._obs = task.reset()
        runner.collect()
        assert set(seen) == {acting} and torch.get_num_threads() == 2  # restored after
        seen.clear()
        runner.ppo.update(runner.buf)
        assert set(seen) == {2}
    finally:
        torch.set_num_threads(before)

"""Each fitness measure (train.fitness) computed as documented, on a task whose figures are
known in advance: every step pays the same reward and moves at the same speed, and every
episode lasts exactly EPISODE steps."""

from __future__ import annotations

import math

import pytest
import torch

import darlei
from darlei import config as cfg
from darlei.errors import ConfigError
from darlei.registry import FITNESS, Entry
from darlei.rl.fitness import check_measure
from darlei.rl.train import train_on_task

REWARD, SPEED, EPISODE = 0.7, 0.3, 10


class ScriptedTask:
    """N envs that ignore the actions: reward REWARD and progress SPEED on every step."""

    obs_dim, act_dim = 3, 2

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs
        self.device = torch.device("cpu")
        self.unstable_resets = 0
        self.dt = 1.0
        self.t = torch.zeros(num_envs, dtype=torch.int64)

    def foot_force_columns(self) -> None:
        """No feet (darlei/tasks/base.py)."""
        return None

    def _obs(self) -> torch.Tensor:
        return torch.stack([self.t.float() / EPISODE, torch.ones(self.num_envs),
                            torch.zeros(self.num_envs)], 1)

    def reset(self) -> torch.Tensor:
        self.t.zero_()
        return self._obs()

    def step(self, actions: torch.Tensor):
        self.t += 1
        truncated = self.t >= EPISODE
        final = self._obs()
        self.t[truncated] = 0
        n = self.num_envs
        info = {"final_obs": final, "progress": torch.full((n,), SPEED),
                "unstable": torch.zeros(n, dtype=torch.bool)}
        return (self._obs(), torch.full((n,), REWARD), torch.zeros(n, dtype=torch.bool),
                truncated, info)

    def close(self) -> None:
        """Nothing to release."""


def config(**sets: object) -> cfg.RunConfig:
    base = ["ppo.horizon=8", "ppo.minibatch_size=64", "train.total_steps=640",
            "train.fitness_window=128", "train.torch_threads=1"]
    return cfg.override(cfg.preset("smoke"), base + [f"{k}={v}" for k, v in sets.items()])


@pytest.mark.parametrize(("key", "expected"), [
    ("mean_reward", REWARD), ("mean_return", REWARD * EPISODE), ("forward_speed", SPEED),
    ("eval_return", REWARD * EPISODE), ("eval_speed", SPEED)])
def test_each_fitness_key(key: str, expected: float) -> None:
    c = config(**{"train.fitness": key, "train.eval_episodes": 3})
    result = train_on_task(ScriptedTask(8), c, 0, None, eval_task=ScriptedTask)
    assert result.fitness_key == key
    assert result.fitness == pytest.approx(expected, rel=1e-6)
    assert result.mean_reward == pytest.approx(REWARD, rel=1e-6)
    assert result.mean_return == pytest.approx(REWARD * EPISODE, rel=1e-6)
    assert result.mean_episode_length == pytest.approx(EPISODE)
    assert result.eval_return == pytest.approx(REWARD * EPISODE, rel=1e-6)
    assert result.eval_episode_length == pytest.approx(EPISODE)
    assert result.eval_speed == pytest.approx(SPEED, rel=1e-6)


def test_no_evaluation_unless_asked_and_eval_keys_need_one() -> None:
    result = train_on_task(ScriptedTask(8), config(), 0, None)
    assert result.fitness == result.mean_reward and math.isnan(result.eval_return)
    with pytest.raises(ConfigError, match="train.eval_episodes is 0"):
        config(**{"train.fitness": "eval_speed"})


@pytest.fixture
def measure():
    """Registers a measure for the test (name, build, **info); removed after."""
    added = []

    def add(name, build, **info):
        FITNESS.add(Entry(name, build, "a test's", info=info))
        added.append(name)
    yield add
    for name in added:
        FITNESS.remove(name)


def test_a_measure_that_reads_the_evaluation_without_needs_eval_is_refused_before_training(
        measure, tmp_path) -> None:
    measure("lazy_eval", lambda m, o: m["eval_speed"] * 2)
    lazy = config(**{"train.fitness": "lazy_eval"})  # the config alone cannot know
    message = (r"^train.fitness: the fitness measure 'lazy_eval' \(from \S+\) "
               r"reads eval_speed, a figure of the deterministic evaluation, which runs only "
               r"with train.eval_episodes > 0: register the measure with "
               r"info=\{'needs_eval': True\} \(or set train.eval_episodes\)$")
    with pytest.raises(ConfigError, match=message):
        check_measure(lazy.train)
    task = ScriptedTask(8)
    with pytest.raises(ConfigError, match=message):
        train_on_task(task, lazy, 0, None)
    assert task.t.sum() == 0  # not one step taken
    with pytest.raises(ConfigError, match=message):
        darlei.evolve(tmp_path / "run", darlei.make_config("smoke", overrides=[
            "train.fitness=lazy_eval"]))
    assert not (tmp_path / "run").exists()  # refused before anything was written
    check_measure(config(**{"train.fitness": "lazy_eval", "train.eval_episodes": 2}).train)


def test_a_measure_that_reads_no_such_figure_is_refused(measure) -> None:
    measure("typo", lambda m, o: m["forward_sped"])
    with pytest.raises(ConfigError, match=r"reads measures\['forward_sped'\], which no training "
                                          r"measures \(the keys: mean_reward, "):
        check_measure(config(**{"train.fitness": "typo"}).train)


def test_the_probe_leaves_a_measure_s_own_arithmetic_to_the_real_call(measure) -> None:
    measure("ratio", lambda m, o: m["mean_return"] / (m["mean_episode_length"] - 1.0))
    check_measure(config(**{"train.fitness": "ratio"}).train)  # 1 / 0 on the probe's 1.0s
    result = train_on_task(ScriptedTask(8), config(**{"train.fitness": "ratio"}), 0, None)
    assert result.fitness == pytest.approx(REWARD * EPISODE / (EPISODE - 1), rel=1e-6)


def test_every_builtin_measure_passes_the_probe() -> None:
    for entry in FITNESS:
        if entry.source == "darlei":
            evals = 2 if entry.info.get("needs_eval") else 0
            check_measure(config(**{"train.fitness": entry.name,
                                    "train.eval_episodes": evals}).train)

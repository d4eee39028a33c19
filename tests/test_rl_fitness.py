"""Each fitness measure (train.fitness) computed as documented, on a task whose figures are
known in advance: every step pays the same reward and moves at the same speed, and every
episode lasts exactly EPISODE steps."""

from __future__ import annotations

import math

import pytest
import torch

from darlei import config as cfg
from darlei.errors import ConfigError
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

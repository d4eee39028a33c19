"""The parity benchmark's trainers on the fake task: same budget, same measurement (rl_games is
the optional parity extra; these tests skip without it)."""

import pytest
import torch

from darlei import config as cfg
from darlei.bench.rl_games_peer import StepRecorder, rl_games_params, train_darlei
from darlei.errors import ConfigError
from tests.fake_task import PointMassTask


def small_config(steps: int) -> cfg.RunConfig:
    return cfg.override(cfg.preset("smoke"), [
        "ppo.horizon=8", "ppo.minibatch_size=32", "train.fitness_window=64",
        "train.torch_threads=1", f"train.total_steps={steps}"])


def test_recorder_measures_fitness_as_the_trainer_does():
    c = small_config(200)
    task = StepRecorder(PointMassTask(num_envs=8, seed=0), c.train.fitness_window)
    out = train_darlei(task, c, seed=0)
    assert out["env_steps"] == 256  # whole rollouts of 8 envs x 8 steps, as rl_games counts
    assert out["fitness"] == pytest.approx(out["trainer_fitness"], rel=1e-6)
    assert len(task.rewards) == 8 and out["sim_fraction"] > 0


def test_rl_games_settings_are_ours():
    c = cfg.preset("demo")
    p = rl_games_params(c, c.task.num_envs, seed=0, threads=2, train_dir="/tmp/x",
                        device=torch.device("cpu"))
    conf, net = p["config"], p["network"]
    assert net["mlp"]["units"] == [256, 128, 64] and net["mlp"]["activation"] == "elu"
    assert net["space"]["continuous"]["sigma_init"]["val"] == c.ppo.init_log_std
    assert conf["horizon_length"] == 32 and conf["minibatch_size"] == 8192
    assert conf["num_actors"] == c.task.num_envs and conf["mini_epochs"] == 4
    assert conf["kl_threshold"] == 0.008 and conf["lr_schedule"] == "adaptive"
    assert conf["reward_shaper"] == {"scale_value": 0.01} and conf["critic_coef"] == 2.0
    assert conf["mixed_precision"] is False and conf["torch_compile"] is False
    assert p["seed"] == 1  # rl_games does not seed for 0
    # what rl_games fixes in its code cannot be set otherwise
    other = cfg.override(c, ["ppo.obs_clip=10"])
    with pytest.raises(ConfigError, match="obs_clip=10"):
        rl_games_params(other, 256, seed=0, threads=2, train_dir="/tmp/x",
                        device=torch.device("cpu"))


def test_rl_games_trains_on_our_task_with_the_same_budget():
    pytest.importorskip("rl_games")
    from darlei.bench.rl_games_peer import train_rl_games

    c = small_config(200)
    precision = torch.get_float32_matmul_precision()
    threads = torch.get_num_threads()
    task = StepRecorder(PointMassTask(num_envs=8, seed=0), c.train.fitness_window)
    out = train_rl_games(task, c, seed=0)
    assert out["env_steps"] == 256 and len(task.rewards) == 8
    measured = torch.tensor([out["fitness"], out["forward_speed"], out["mean_lr"]])
    assert torch.isfinite(measured).all()
    assert 1e-6 <= out["mean_lr"] <= 1e-2
    # rl_games' process-wide settings are put back
    assert torch.get_float32_matmul_precision() == precision
    assert torch.get_num_threads() == threads

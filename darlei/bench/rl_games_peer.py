"""The parity benchmark's trainers: rl_games 1.6.5 `a2c_continuous` and our PPO on one task.

rl_games is the library DARLEI trained with; it is an optional extra (`pip install -e
".[parity]"`), imported only here. It runs on our own `LocomotionTask`, wrapped the way
IsaacGymEnvs wraps its batched tasks: a vecenv type registered with `rl_games.common.vecenv`
and an env configuration whose creator returns the task. Its settings are taken field by field
from our PPOConfig (network, Ant hyperparameters), so both trainers see the same problem.

Both trainers see the task through one `StepRecorder`, which measures what the comparison
reports in the same way for both: fitness (mean unscaled reward per env step over the last
`train.fitness_window` env steps, as our trainer defines it), forward speed over the same
window, the time spent inside `task.step`, and the episode returns.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
import time
from collections import deque
from typing import Any

import torch

from darlei.config import RunConfig
from darlei.errors import ConfigError
from darlei.rl.runner import Runner, Task
from darlei.threads import torch_threads

RL_GAMES_VERSION = "1.6.5"
"""The rl_games release the peer is written and checked against."""
ENV_NAME = "darlei_task"
VECENV_TYPE = "DARLEI"


class StepRecorder:
    """A task seen through a window: per-step reward and progress sums, sim time, returns."""

    def __init__(self, task: Task, window: int) -> None:
        self.task = task
        self.num_envs, self.obs_dim, self.act_dim = task.num_envs, task.obs_dim, task.act_dim
        self.device = task.device
        steps = max(1, math.ceil(window / task.num_envs))
        self.rewards: deque[float] = deque(maxlen=steps)
        self.progress: deque[float] = deque(maxlen=steps)
        self.returns: deque[float] = deque(maxlen=100)
        self._ret = torch.zeros(task.num_envs, device=task.device)
        self.env_steps = 0
        self.sim_s = 0.0

    @property
    def unstable_resets(self) -> int:
        return self.task.unstable_resets

    @property
    def dt(self) -> float:
        return self.task.dt

    def foot_force_columns(self) -> tuple[slice, float] | None:
        return self.task.foot_force_columns()

    def reset(self) -> torch.Tensor:
        return self.task.reset()

    def begin_training(self) -> None:
        """Forward the task's start-of-training hook (LocomotionTask spreads its clocks)."""
        begin = getattr(self.task, "begin_training", None)
        if begin is not None:
            begin()

    def step(self, actions: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        t0 = time.perf_counter()
        out = self.task.step(actions)
        self.sim_s += time.perf_counter() - t0
        _, reward, terminated, truncated, info = out
        self.rewards.append(float(reward.sum()))
        self.progress.append(float(info["progress"].sum()))
        self.env_steps += self.num_envs
        self._ret += reward
        done = terminated | truncated
        if bool(done.any()):
            self.returns.extend(self._ret[done].tolist())
            self._ret[done] = 0.0
        return out

    def close(self) -> None:
        self.task.close()

    def summary(self, wall_s: float) -> dict[str, float]:
        """Fitness, speed, mean return, throughput and sim share of what was recorded."""
        per = len(self.rewards) * self.num_envs
        return {
            "fitness": sum(self.rewards) / per if per else math.nan,
            "forward_speed": sum(self.progress) / per if per else math.nan,
            "mean_return": (sum(self.returns) / len(self.returns)) if self.returns else math.nan,
            "env_steps": self.env_steps, "wall_s": wall_s,
            "env_steps_per_s": self.env_steps / wall_s if wall_s > 0 else math.nan,
            "sim_fraction": self.sim_s / wall_s if wall_s > 0 else math.nan,
        }


def train_darlei(task: StepRecorder, config: RunConfig, seed: int) -> dict[str, Any]:
    """Our PPO on the recorded task for `config.train.total_steps` env steps."""
    with torch_threads(config.train.torch_threads):
        t0 = time.perf_counter()
        runner = Runner(task, config.ppo, config.train, seed)
        runner.train(config.train.total_steps)
        wall = time.perf_counter() - t0
    out = task.summary(wall)
    out["mean_lr"] = sum(r["lr"] for r in runner.curve) / len(runner.curve)
    out["trainer_fitness"] = runner.fitness()  # the trainer's own figure, equal to `fitness`
    return out


def require_rl_games() -> str:
    """rl_games' version; ConfigError naming the extra when it is missing or another release."""
    try:
        from importlib.metadata import version

        import rl_games  # noqa: F401
    except ImportError:
        raise ConfigError("the parity benchmark needs rl_games: pip install -e '.[parity]'"
                          ) from None
    found = version("rl-games")
    if found != RL_GAMES_VERSION:
        raise ConfigError(f"the parity benchmark is written for rl-games=={RL_GAMES_VERSION}, "
                          f"found {found}: pip install -e '.[parity]'")
    return found


def rl_games_params(config: RunConfig, num_envs: int, seed: int, threads: int, train_dir: str,
                    device: torch.device) -> dict[str, Any]:
    """The rl_games experiment equal to our PPOConfig (IsaacGymEnvs' Ant config with our
    values) for a task of `num_envs` envs.

    Fixed in rl_games and equal to our defaults: observation and value clamps (+-5), the bounds
    loss' soft bound (1.1) and the adaptive learning rate's bounds (1e-6, 1e-2).
    """
    p, n = config.ppo, num_envs
    fixed = {"obs_clip": 5.0, "bounds_soft": 1.1, "lr_min": 1e-6, "lr_max": 1e-2}
    other = [f"ppo.{k}={getattr(p, k)}" for k, v in fixed.items() if getattr(p, k) != v]
    if other:
        raise ConfigError(f"rl_games fixes {', '.join(f'{k}={v}' for k, v in fixed.items())}; "
                          f"the parity benchmark cannot match {', '.join(other)}")
    return {
        "seed": seed + 1,  # rl_games skips seeding for seed 0
        "torch_threads": threads,
        "algo": {"name": "a2c_continuous"},
        "model": {"name": "continuous_a2c_logstd"},
        "network": {
            "name": "actor_critic", "separate": False,
            "space": {"continuous": {
                "mu_activation": "None", "sigma_activation": "None",
                "mu_init": {"name": "default"},
                "sigma_init": {"name": "const_initializer", "val": p.init_log_std},
                "fixed_sigma": True}},
            "mlp": {"units": list(p.hidden_sizes), "activation": p.activation, "d2rl": False,
                    "initializer": {"name": "default"}, "regularizer": {"name": "None"}},
        },
        "config": {
            "name": "darlei_parity", "full_experiment_name": "darlei_parity",
            "env_name": ENV_NAME, "device": str(device), "multi_gpu": False, "ppo": True,
            "mixed_precision": p.mixed_precision and device.type == "cuda",
            "normalize_input": p.normalize_input, "normalize_value": p.normalize_value,
            "value_bootstrap": p.value_bootstrap, "num_actors": n,
            "reward_shaper": {"scale_value": p.reward_scale},
            "normalize_advantage": p.normalize_advantage, "gamma": p.gamma, "tau": p.gae_lambda,
            "learning_rate": p.learning_rate,
            "lr_schedule": "adaptive" if p.lr_schedule == "adaptive" else "constant",
            "schedule_type": "legacy", "kl_threshold": p.kl_threshold,
            "max_frames": config.train.total_steps, "save_best_after": 10**9,
            "save_frequency": 0, "print_stats": False, "torch_compile": False,
            "grad_norm": p.grad_norm, "entropy_coef": p.entropy_coef,
            "truncate_grads": p.truncate_grads, "e_clip": p.clip_ratio,
            "clip_value": p.clip_value, "horizon_length": p.horizon,
            "minibatch_size": min(p.minibatch_size, n * p.horizon), "mini_epochs": p.mini_epochs,
            "critic_coef": p.critic_coef, "bounds_loss_coef": p.bounds_loss_coef,
            "games_to_track": 100, "train_dir": train_dir,
        },
    }


def _vecenv_class() -> type:
    from gymnasium import spaces
    from rl_games.common import env_configurations
    from rl_games.common.ivecenv import IVecEnv

    class TaskVecEnv(IVecEnv):
        """rl_games' view of one batched task (IsaacGymEnvs' RLGPUEnv pattern)."""

        def __init__(self, config_name: str, num_actors: int, **kwargs: Any) -> None:
            self.task = env_configurations.configurations[config_name]["env_creator"](**kwargs)
            if num_actors != self.task.num_envs:
                raise ConfigError(f"rl_games asked for {num_actors} actors, the task has "
                                  f"{self.task.num_envs} envs")

        def step(self, actions: torch.Tensor) -> tuple[Any, ...]:
            obs, reward, terminated, truncated, _ = self.task.step(actions)
            dones = (terminated | truncated).to(torch.uint8)
            # the timeout flag of the transition itself; rl_games bootstraps it its own way
            return obs, reward, dones, {"time_outs": truncated & ~terminated}

        def reset(self) -> torch.Tensor:
            obs = self.task.reset()
            self.task.begin_training()
            return obs

        def get_number_of_agents(self) -> int:
            return 1

        def get_env_info(self) -> dict[str, Any]:
            t = self.task
            return {"action_space": spaces.Box(-1.0, 1.0, (t.act_dim,)),
                    "observation_space": spaces.Box(-math.inf, math.inf, (t.obs_dim,)),
                    "agents": 1, "value_size": 1}

    return TaskVecEnv


def _lr_observer() -> Any:
    from rl_games.common.algo_observer import AlgoObserver

    class LrObserver(AlgoObserver):
        """Records the learning rate after every epoch (the issue's diagnosis)."""

        def __init__(self) -> None:
            super().__init__()
            self.lrs: list[float] = []
            self.algo: Any = None

        def after_init(self, algo: Any) -> None:
            self.algo = algo

        def after_print_stats(self, frame: int, epoch_num: int, total_time: float) -> None:
            self.lrs.append(float(self.algo.last_lr))

    return LrObserver()


def train_rl_games(task: StepRecorder, config: RunConfig, seed: int) -> dict[str, Any]:
    """rl_games' a2c_continuous on the recorded task for `config.train.total_steps` env steps.

    Runs through rl_games' own Runner with torch.compile off (DARLEI's rl_games had none) and
    its console output swallowed; torch's global RNG and float32 matmul precision, which
    rl_games sets, are restored afterwards.
    """
    require_rl_games()
    from rl_games.common import env_configurations, vecenv
    from rl_games.torch_runner import Runner as RlGamesRunner

    vecenv_cls = _vecenv_class()
    vecenv.register(VECENV_TYPE, lambda name, n, **kw: vecenv_cls(name, n, **kw))
    env_configurations.register(ENV_NAME, {"vecenv_type": VECENV_TYPE,
                                           "env_creator": lambda **kw: task})
    observer = _lr_observer()
    precision = torch.get_float32_matmul_precision()
    with (torch_threads(config.train.torch_threads), torch.random.fork_rng(devices=[]),
          tempfile.TemporaryDirectory(prefix="darlei-rl-games-") as train_dir,
          contextlib.redirect_stdout(io.StringIO())):
        params = rl_games_params(config, task.num_envs, seed, torch.get_num_threads(),
                                 train_dir, torch.device(task.device))
        t0 = time.perf_counter()
        try:
            runner = RlGamesRunner(observer)
            runner.load({"params": params})
            runner.run({"train": True})
        finally:
            torch.set_float32_matmul_precision(precision)
        wall = time.perf_counter() - t0
    out = task.summary(wall)
    out["mean_lr"] = sum(observer.lrs) / len(observer.lrs) if observer.lrs else math.nan
    return out

"""The peer trainer of `darlei bench train`: Stable-Baselines3 PPO on CreatureEnv.

Matched to our PPO where SB3 has the knob (see docs/training.md for the table): n_steps =
horizon, one minibatch of min(32768, envs x horizon), 4 epochs, gamma 0.99, lambda 0.95, clip
0.2 for policy and value, value coefficient 1 (= rl_games' 0.5 x critic_coef 2), no entropy,
[256, 128, 64] ELU, log-sigma 0, advantage normalization, VecNormalize on observations (clip 5),
rewards x0.01 for learning. SB3 cannot share the trunk (net_arch builds separate actor and
critic MLPs since 1.8), has no value normalization, no bounds loss and no KL-adaptive learning
rate (fixed 3e-4), and always clips gradients (set to a bound that never binds).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
import torch

from darlei.config import RunConfig
from darlei.seeding import derive_seed


@dataclass(frozen=True)
class PeerResult:
    """What the benchmark compares: fitness and speed over the same window, and throughput."""

    vec_env: str
    fitness: float
    forward_speed: float
    mean_return: float
    env_steps: int
    wall_s: float
    env_steps_per_s: float
    sim_fraction: float


def _recorder(window_steps: int, reward_scale: float):
    """A VecEnvWrapper class that records raw rewards/progress and scales rewards for learning."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class Recorder(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            n = venv.num_envs
            self.rewards: deque[float] = deque(maxlen=max(1, math.ceil(window_steps / n)))
            self.progress: deque[float] = deque(maxlen=self.rewards.maxlen)
            self.returns: deque[float] = deque(maxlen=100)
            self._ret = np.zeros(n)
            self.sim_s = 0.0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            t0 = time.perf_counter()
            obs, rew, done, infos = self.venv.step_wait()
            self.sim_s += time.perf_counter() - t0
            self.rewards.append(float(rew.sum()))
            self.progress.append(float(sum(i.get("progress", 0.0) for i in infos)))
            self._ret += rew
            for k in np.flatnonzero(done):
                self.returns.append(float(self._ret[k]))
                self._ret[k] = 0.0
            return obs, rew * reward_scale, done, infos

    return Recorder


def _make_vec(xml: str, config: RunConfig, seed: int, kind: str):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from darlei.bench.gym_env import CreatureEnv

    task = replace(config.task, num_envs=1)
    fns = [lambda: CreatureEnv(xml, task) for _ in range(config.task.num_envs)]
    venv = DummyVecEnv(fns) if kind == "dummy" else SubprocVecEnv(fns, start_method="fork")
    venv.seed(seed)
    return venv


def probe_vec_env(xml: str, config: RunConfig, seed: int, steps: int = 30) -> dict[str, float]:
    """Env steps/s of DummyVecEnv and SubprocVecEnv with random actions (to pick the faster)."""
    rates = {}
    for kind in ("dummy", "subproc"):
        venv = _make_vec(xml, config, seed, kind)
        try:
            venv.reset()
            rng = np.random.default_rng(derive_seed(seed, "bench", "probe"))
            shape = (venv.num_envs, venv.action_space.shape[0])
            t0 = time.perf_counter()
            for _ in range(steps):
                venv.step(rng.uniform(-1, 1, shape))
            rates[kind] = steps * venv.num_envs / (time.perf_counter() - t0)
        finally:
            venv.close()
    return rates


def train_sb3(xml: str, config: RunConfig, seed: int, vec_env: str = "dummy") -> PeerResult:
    """Train SB3 PPO for config.train.total_steps env steps; fitness as ours (module doc)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    p, n = config.ppo, config.task.num_envs
    venv = _make_vec(xml, config, seed, vec_env)
    rec = _recorder(config.train.fitness_window, p.reward_scale)(venv)
    norm = VecNormalize(rec, norm_obs=True, norm_reward=False, clip_obs=p.obs_clip,
                        gamma=p.gamma)
    model = PPO(
        "MlpPolicy", norm, learning_rate=p.learning_rate, n_steps=p.horizon,
        batch_size=min(p.minibatch_size, n * p.horizon), n_epochs=p.mini_epochs, gamma=p.gamma,
        gae_lambda=p.gae_lambda, clip_range=p.clip_ratio,
        clip_range_vf=p.clip_ratio if p.clip_value else None,
        normalize_advantage=p.normalize_advantage, ent_coef=p.entropy_coef,
        vf_coef=0.5 * p.critic_coef, max_grad_norm=p.grad_norm if p.truncate_grads else 1e9,
        policy_kwargs=dict(net_arch=list(p.hidden_sizes), activation_fn=torch.nn.ELU,
                           log_std_init=p.init_log_std, ortho_init=False),
        seed=derive_seed(seed, "sb3") % 2**31, device="cpu", verbose=0)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=config.train.total_steps)
    finally:
        wall = time.perf_counter() - t0
        norm.close()
    steps = int(model.num_timesteps)
    window = len(rec.rewards) * n
    return PeerResult(
        vec_env=vec_env, fitness=sum(rec.rewards) / window,
        forward_speed=sum(rec.progress) / window,
        mean_return=float(np.mean(rec.returns)) if rec.returns else math.nan,
        env_steps=steps, wall_s=wall, env_steps_per_s=steps / wall, sim_fraction=rec.sim_s / wall)

"""The collect/update loop: roll out the policy in a batched task, then update it with PPO.

Progress leaves the loop only through callbacks (progress bar, TensorBoard, the store). The
loop times itself: `sim` is time inside `task.step`, `learn` is the policy's forward passes
while acting plus GAE and the PPO update; everything else (buffers, bookkeeping, callbacks) is
`other`.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from collections.abc import Callable, Mapping

import torch

from darlei.config import PPOConfig, TrainConfig
from darlei.rl.behaviour import BehaviourMeter
from darlei.rl.footprint import check_bounds, check_training
from darlei.rl.network_catalog import network_for
from darlei.rl.networks import ActorCritic, neg_log_prob
from darlei.rl.ppo import PPO, per_sample
from darlei.rl.storage import RolloutBuffer
from darlei.seeding import derive_seed
from darlei.tasks.base import Task
from darlei.threads import torch_threads

GAMES_TO_TRACK = 100
"""Completed episodes averaged for the mean return and length (rl_games' games_to_track)."""

ONE_THREAD_ACTING_ENVS = 2048
"""Up to this many envs, the rollout's forward passes run on one torch thread (CPU only): on
batches this small, waking a second, sleeping OpenMP thread (OMP_WAIT_POLICY=PASSIVE) for every
op costs more than it saves. Measured on 2 cores for the demo network: 256 envs 2.0-2.5 us per
env on one thread against 4.7-5.1 on two; 1024 envs 2.3-3.2 against 3.2-3.7; 4096 envs 2.7-3.2
against 2.5-2.6 (docs/training.md). The PPO update keeps `train.torch_threads`."""

InitialState = Callable[[ActorCritic], Mapping[str, torch.Tensor]]
"""A warm start: the fresh network in, the state dict to load into it out (darlei/rl/inherit.py)."""


class Callback:
    """Hooks called by the runner; override the ones you need."""

    def on_start(self, runner: Runner) -> None:
        """Before the first rollout."""

    def on_update(self, runner: Runner, record: dict[str, float]) -> None:
        """After each update, with that update's curve record."""

    def on_end(self, runner: Runner) -> None:
        """After the last update, or when training was interrupted."""


class EpisodeTracker:
    """Returns and lengths of running episodes, and a ring of the last completed ones."""

    def __init__(self, num_envs: int, device: torch.device, size: int = GAMES_TO_TRACK) -> None:
        self.ret = torch.zeros(num_envs, device=device)
        self.length = torch.zeros(num_envs, device=device)
        self.done_ret = torch.zeros(size, device=device)
        self.done_len = torch.zeros(size, device=device)
        self.size, self.filled, self.ptr = size, 0, 0

    def step(self, reward: torch.Tensor, done: torch.Tensor) -> None:
        self.ret += reward
        self.length += 1
        ids = done.nonzero().squeeze(1)
        k = int(ids.numel())
        if k:
            ids = ids[-self.size:]
            k = int(ids.numel())
            slots = (self.ptr + torch.arange(k, device=ids.device)) % self.size
            self.done_ret[slots] = self.ret[ids]
            self.done_len[slots] = self.length[ids]
            self.ptr = (self.ptr + k) % self.size
            self.filled = min(self.size, self.filled + k)
            self.ret[ids] = 0.0
            self.length[ids] = 0.0

    def means(self) -> tuple[float, float]:
        """(mean return, mean length) of the last completed episodes; NaN before the first."""
        if self.filled == 0:
            return math.nan, math.nan
        n = self.filled
        return float(self.done_ret[:n].mean()), float(self.done_len[:n].mean())


class Runner:
    """Trains one ActorCritic on one task; see the module docstring."""

    def __init__(self, task: Task, ppo_cfg: PPOConfig, train_cfg: TrainConfig, seed: int,
                 callbacks: tuple[Callback, ...] = (),
                 initial_state: InitialState | None = None) -> None:
        """`initial_state`, for a warm start, is called with the freshly initialised network
        and returns the state dict (weights and normaliser statistics) to start from instead."""
        self.task, self.cfg, self.train_cfg = task, ppo_cfg, train_cfg
        self.device = torch.device(task.device)
        self.seed = seed
        self.callbacks = callbacks
        if self.device.type == "cpu":  # before the network and buffers are allocated
            check_training(ppo_cfg, task.num_envs, task.obs_dim, task.act_dim)
        elif self.device.type == "cuda":  # after the simulator took its share of the GPU
            check_training(ppo_cfg, task.num_envs, task.obs_dim, task.act_dim,
                           have=torch.cuda.mem_get_info(self.device)[0], where=str(self.device))
        else:
            check_bounds(ppo_cfg, task.num_envs)
        with torch.random.fork_rng(devices=[]):  # seeded init without touching global RNGs
            torch.manual_seed(derive_seed(seed, "ppo", "init"))
            self.net = network_for(task, ppo_cfg).to(self.device)
        if initial_state is not None:  # before the optimizer is made from the parameters
            self.net.load_state_dict(initial_state(self.net))
        self.act_gen = torch.Generator(device=self.device)
        self.act_gen.manual_seed(derive_seed(seed, "ppo", "actions"))
        self.ppo = PPO(self.net, ppo_cfg, self.device)
        n, h = task.num_envs, ppo_cfg.horizon
        self.buf = RolloutBuffer(h, n, task.obs_dim, task.act_dim, self.device,
                                 per_sample_std=per_sample(self.net))
        self.episodes = EpisodeTracker(n, self.device)
        window = max(1, math.ceil(train_cfg.fitness_window / n))
        self.window_reward: deque[float] = deque(maxlen=window)
        self.window_progress: deque[float] = deque(maxlen=window)
        self.behaviour = BehaviourMeter(task, window, self.device)
        """Foot contacts over the fitness window and torso displacement per episode."""
        self.curve: list[dict[str, float]] = []
        self.env_steps = 0
        self.updates = 0
        self.times = {"sim": 0.0, "learn": 0.0, "wall": 0.0}
        self.unstable = 0
        self.zero_shot_steps = 0
        """Env steps `zero_shot` acted before training (not in env_steps)."""
        self._obs: torch.Tensor | None = None

    # ---- metrics -------------------------------------------------------------------------
    def fitness(self) -> float:
        """Mean unscaled reward per env step over the fitness window (NaN before any step)."""
        if not self.window_reward:
            return math.nan
        return sum(self.window_reward) / (len(self.window_reward) * self.task.num_envs)

    def forward_speed(self) -> float:
        """Mean speed towards the target (m/s) over the fitness window."""
        if not self.window_progress:
            return math.nan
        return sum(self.window_progress) / (len(self.window_progress) * self.task.num_envs)

    # ---- the loop ------------------------------------------------------------------------
    def _values(self, obs: torch.Tensor) -> torch.Tensor:
        _, _, v = self.net(self.net.norm_obs(obs))
        return self.net.denorm_value(v)

    def acting_threads(self) -> contextlib.AbstractContextManager:
        """The torch threads of the rollout: one on a CPU batch of at most
        ONE_THREAD_ACTING_ENVS envs, else the training's."""
        if self.device.type == "cpu" and self.task.num_envs <= ONE_THREAD_ACTING_ENVS:
            return torch_threads(1)
        return contextlib.nullcontext()

    def collect(self) -> None:
        """One rollout of `horizon` steps into the buffer, then GAE."""
        with self.acting_threads():
            self._collect()

    def _collect(self) -> None:
        cfg, buf, net, task = self.cfg, self.buf, self.net, self.task
        clock = time.perf_counter
        self.ppo.begin_rollout()
        obs = self._obs
        sim = learn = 0.0
        for t in range(buf.horizon):
            t0 = clock()
            with torch.inference_mode():
                mu, log_std, v = net(net.norm_obs(obs))
                noise = torch.randn(mu.shape, generator=self.act_gen, device=mu.device)
                a = mu + noise * log_std.exp()
                buf.obs[t] = obs
                buf.actions[t] = a
                buf.mu[t] = mu
                if buf.log_std is not None:
                    buf.log_std[t] = log_std
                buf.neglogp[t] = neg_log_prob(a, mu, log_std)
                buf.values[t] = net.denorm_value(v)
            t1 = clock()
            obs, reward, terminated, truncated, info = task.step(a.clamp(-1.0, 1.0))
            t2 = clock()
            with torch.inference_mode():
                done = terminated | truncated
                scaled = reward * cfg.reward_scale
                if cfg.value_bootstrap:
                    boot = truncated & ~terminated
                    if bool(boot.any()):
                        ids = boot.nonzero().squeeze(1)
                        scaled[ids] += cfg.gamma * self._values(info["final_obs"][ids])
                t3 = clock()
                buf.rewards[t] = scaled
                buf.raw_rewards[t] = reward
                buf.progress[t] = info["progress"]
                self.behaviour.step(info["final_obs"], info["progress"], done)
                buf.dones[t] = done
                self.episodes.step(reward, done)
                if "unstable" in info:
                    self.unstable += int(info["unstable"].sum())
            sim += t2 - t1
            learn += (t1 - t0) + (t3 - t2)
        t0 = clock()
        with torch.inference_mode():
            last = self._values(obs)
        buf.compute_gae(last, cfg.gamma, cfg.gae_lambda)
        learn += clock() - t0
        self._obs = obs
        self.env_steps += buf.horizon * buf.num_envs
        self.window_reward.extend(buf.raw_rewards.sum(1).tolist())
        self.window_progress.extend(buf.progress.sum(1).tolist())
        self.times["sim"] += sim
        self.times["learn"] += learn

    def start(self) -> None:
        """Reset the task and begin training (the first call only): see `train`."""
        if self._obs is None:
            t0 = time.perf_counter()
            self._obs = self.task.reset()
            begin = getattr(self.task, "begin_training", None)
            if begin is not None:  # e.g. LocomotionTask spreads its episode clocks here
                begin()
            self.times["sim"] += time.perf_counter() - t0

    def zero_shot(self, steps: int) -> float:
        """The starting policy's fitness on the task, before any update: rollouts of at least
        `steps` env steps, acting as in training (sampled actions), then the fitness window,
        the counters and the clocks start again, so training is measured as without it (its
        episodes go on from where the rollouts left them)."""
        self.start()
        rollouts = max(1, math.ceil(steps / (self.buf.horizon * self.buf.num_envs)))
        for _ in range(rollouts):
            self.collect()
        fitness = self.fitness()
        self.zero_shot_steps = self.env_steps
        self.window_reward.clear()
        self.window_progress.clear()
        self.behaviour = BehaviourMeter(self.task, self.window_reward.maxlen or 1, self.device)
        self.env_steps = 0
        self.times = {"sim": 0.0, "learn": 0.0, "wall": 0.0}
        return fitness

    def train(self, total_steps: int) -> None:
        """Collect and update until `total_steps` env steps are done (at least one update).

        The first call resets the task and then calls its optional `begin_training()` (a task
        without one is fine): LocomotionTask draws its envs' episode clocks there.

        On KeyboardInterrupt the loop stops where it is and calls the callbacks' on_end before
        re-raising, so the caller can save a checkpoint of the (consistent) current policy.
        """
        start = time.perf_counter()
        wall0 = self.times["wall"]
        self.start()
        for cb in self.callbacks:
            cb.on_start(self)
        try:
            while True:
                self.collect()
                t0 = time.perf_counter()
                stats = self.ppo.update(self.buf)
                self.times["learn"] += time.perf_counter() - t0
                self.updates += 1
                self.times["wall"] = wall0 + time.perf_counter() - start
                ret, length = self.episodes.means()
                record = {
                    "update": float(self.updates), "env_steps": float(self.env_steps),
                    "wall_s": self.times["wall"], "fitness": self.fitness(),
                    "mean_return": ret, "mean_episode_length": length,
                    "forward_speed": self.forward_speed(),
                    "update_speed": float(self.buf.progress.mean()),
                    "lr": stats.lr, "kl": stats.kl, "actor_loss": stats.actor_loss,
                    "critic_loss": stats.critic_loss, "bounds_loss": stats.bounds_loss,
                    "entropy": stats.entropy, "sigma": stats.sigma,
                }
                self.curve.append(record)
                for cb in self.callbacks:
                    cb.on_update(self, record)
                if self.env_steps >= total_steps:
                    break
        finally:
            self.times["wall"] = wall0 + time.perf_counter() - start
            for cb in self.callbacks:
                cb.on_end(self)

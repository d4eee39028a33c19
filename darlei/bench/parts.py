"""What each part of a training costs alone, on the batch a training uses.

A training step is simulation (`task.step`), policy inference while acting, and its share of
the PPO update. Measured apart, on the same creature, envs and horizon, their costs per env step
add up to the fastest a training could be if nothing else took time: the limit that `darlei
bench train` compares our end-to-end throughput with.

The parts run on a task and runner of their own, so measuring them leaves a training untouched,
and one rollout at a time, so `darlei bench train` can interleave them with its end-to-end
training: on a machine whose speed drifts (a shared host), parts measured in one block before
or after the training compare two different machines.
"""

from __future__ import annotations

import time
from typing import Any

import torch

from darlei import config as cfg


class PartsMeter:
    """Times the parts one rollout at a time; `result()` averages every rollout measured.

    Built with the training's torch threads in force (the caller's `torch_threads` block): one
    warm-up rollout fills the buffer and the normalizers.
    """

    def __init__(self, xml: str, config: cfg.RunConfig, seed: int) -> None:
        from darlei.contracts.job import make_job
        from darlei.rl.runner import Runner
        from darlei.tasks.build import build_task

        self.task = build_task(make_job(config, seed, xml))
        try:
            self.runner = Runner(self.task, config.ppo, config.train, seed)
            self.runner._obs = self.task.reset()
            self.runner.collect()
            self.runner.ppo.update(self.runner.buf)
        except BaseException:
            self.task.close()
            raise
        self.gen = torch.Generator().manual_seed(seed)
        self.sim = self.infer = self.update = 0.0
        self.rollouts = 0

    def measure(self) -> None:
        """One rollout of each part: a horizon of `task.step` with random actions, a horizon
        of the policy's forward pass and action draw on the buffer's observations (on the
        rollout's threads, as the runner acts), and one PPO update of the full batch."""
        from darlei.rl.networks import neg_log_prob

        clock, task, runner = time.perf_counter, self.task, self.runner
        n, h = task.num_envs, runner.buf.horizon
        t0 = clock()
        for _ in range(h):
            task.step(torch.rand(n, task.act_dim, generator=self.gen) * 2 - 1)
        self.sim += clock() - t0
        obs, net = runner.buf.obs, runner.net
        t0 = clock()
        with torch.inference_mode(), runner.acting_threads():
            for t in range(h):
                mu, log_std, v = net(net.norm_obs(obs[t]))
                a = mu + torch.randn(mu.shape, generator=self.gen) * log_std.exp()
                neg_log_prob(a, mu, log_std)
                net.denorm_value(v)
        self.infer += clock() - t0
        t0 = clock()
        runner.ppo.update(runner.buf)
        self.update += clock() - t0
        self.rollouts += 1

    def result(self) -> dict[str, Any]:
        """Seconds per env step of each part, and the limit they give (env steps/s)."""
        steps = max(self.rollouts, 1) * self.task.num_envs * self.runner.buf.horizon
        parts = {"sim_s_per_step": self.sim / steps, "inference_s_per_step": self.infer / steps,
                 "update_s_per_step": self.update / steps}
        total = sum(parts.values())
        return {**parts, "limit_steps_per_s": 1.0 / total if total > 0 else float("nan"),
                "rollouts": self.rollouts}

    def close(self) -> None:
        self.task.close()


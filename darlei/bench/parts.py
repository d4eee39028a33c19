"""What each part of a training costs alone, on the batch a training uses.

A training step is simulation (`task.step`), policy inference while acting, and its share of
the PPO update. Measured apart, on the same creature, envs and horizon, their costs per env step
add up to the fastest a training could be if nothing else took time: the limit that `darlei
bench train` compares our end-to-end throughput with.
"""

from __future__ import annotations

import time
from typing import Any

import torch

from darlei import config as cfg
from darlei.threads import torch_threads


def measure_parts(xml: str, config: cfg.RunConfig, seed: int, rollouts: int = 3
                  ) -> dict[str, Any]:
    """Seconds per env step of the simulator, of inference and of the PPO update, and the limit.

    One warm-up rollout fills the buffer and the normalizers; then `rollouts` times: a horizon
    of `task.step` with random actions, a horizon of the policy's forward pass and action draw
    on the observations, and one PPO update of the full batch.
    """
    from darlei.rl.networks import neg_log_prob
    from darlei.rl.runner import Runner
    from darlei.tasks.locomotion import LocomotionTask

    clock = time.perf_counter
    with torch_threads(config.train.torch_threads):
        task = LocomotionTask(xml, config.task, seed)
        try:
            runner = Runner(task, config.ppo, config.train, seed)
            runner._obs = task.reset()
            runner.collect()
            runner.ppo.update(runner.buf)
            n, h = task.num_envs, config.ppo.horizon
            gen = torch.Generator().manual_seed(seed)
            sim = infer = update = 0.0
            for _ in range(rollouts):
                t0 = clock()
                for _ in range(h):
                    task.step(torch.rand(n, task.act_dim, generator=gen) * 2 - 1)
                sim += clock() - t0
                obs = runner.buf.obs
                t0 = clock()
                with torch.inference_mode():
                    for t in range(h):
                        mu, log_std, v = runner.net(runner.net.norm_obs(obs[t]))
                        a = mu + torch.randn(mu.shape, generator=gen) * log_std.exp()
                        neg_log_prob(a, mu, log_std)
                        runner.net.denorm_value(v)
                infer += clock() - t0
                t0 = clock()
                runner.ppo.update(runner.buf)
                update += clock() - t0
        finally:
            task.close()
    steps = rollouts * n * h
    parts = {"sim_s_per_step": sim / steps, "inference_s_per_step": infer / steps,
             "update_s_per_step": update / steps}
    return {**parts, "limit_steps_per_s": 1.0 / sum(parts.values()), "rollouts": rollouts}

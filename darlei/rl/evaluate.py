"""Run a policy for whole episodes: the measurement behind `darlei play` and the learning test."""

from __future__ import annotations

import torch

from darlei.rl.networks import ActorCritic
from darlei.rl.runner import Task


@torch.inference_mode()
def evaluate(net: ActorCritic, task: Task, *, max_steps: int,
             generator: torch.Generator | None = None) -> dict[str, float]:
    """The first episode of every env of `task`, with the deterministic policy by default.

    Returns the mean return and length over those episodes and the mean speed towards the
    target over all their steps (envs still running after `max_steps` count as cut there).
    """
    n = task.num_envs
    obs = task.reset()
    active = torch.ones(n, dtype=torch.bool, device=task.device)
    ret = torch.zeros(n, device=task.device)
    length = torch.zeros(n, device=task.device)
    progress = torch.zeros(n, device=task.device)
    for _ in range(max_steps):
        actions = net.act(obs, generator)
        obs, reward, terminated, truncated, info = task.step(actions)
        ret += torch.where(active, reward, 0.0)
        progress += torch.where(active, info["progress"], 0.0)
        length += active.float()
        active &= ~(terminated | truncated)
        if not bool(active.any()):
            break
    return {"episodes": float(n), "mean_return": float(ret.mean()),
            "mean_episode_length": float(length.mean()),
            "forward_speed": float(progress.sum() / length.sum().clamp_min(1.0))}

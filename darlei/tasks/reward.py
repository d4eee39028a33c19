"""The reward of the locomotion task (the paper's equation (1), docs/task.md), batched in torch.

r = progress + alive + up + heading - action cost - energy cost - joint-limit cost, replaced by
the death cost on the step the torso falls. Progress is the speed towards the target in m/s:
the potential -distance/dt rises by distance covered / dt.
"""

from __future__ import annotations

import torch

from darlei.config import TaskConfig


def reward_terms(progress: torch.Tensor, up_proj: torch.Tensor, heading_proj: torch.Tensor,
                 actions: torch.Tensor, joint_vel_scaled: torch.Tensor,
                 joint_pos_unit: torch.Tensor, cfg: TaskConfig) -> dict[str, torch.Tensor]:
    """Each term of the reward, (N,) each, with its sign (costs are negative)."""
    ones = torch.ones_like(progress)
    heading = torch.where(heading_proj > cfg.heading_threshold, ones,
                          heading_proj / cfg.heading_threshold)
    at_limit = (joint_pos_unit.abs() > cfg.joint_limit_threshold).sum(-1)
    return {
        "progress": cfg.progress_weight * progress,
        "alive": cfg.alive_reward * ones,
        "up": torch.where(up_proj > cfg.up_threshold, cfg.up_reward * ones, 0.0 * ones),
        "heading": cfg.heading_weight * heading,
        "action": -cfg.action_cost * (actions * actions).sum(-1),
        "energy": -cfg.energy_cost * (actions * joint_vel_scaled).abs().sum(-1),
        "joint_limit": -cfg.joint_limit_cost * at_limit.to(progress.dtype),
    }


def total_reward(terms: dict[str, torch.Tensor], fallen: torch.Tensor,
                 cfg: TaskConfig) -> torch.Tensor:
    """The sum of the terms, or the death cost where the torso fell this step."""
    total = torch.stack(tuple(terms.values())).sum(0)
    return torch.where(fallen, torch.full_like(total, cfg.death_cost), total)

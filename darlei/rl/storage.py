"""The preallocated rollout buffer and generalized advantage estimation.

One rollout is `horizon` steps of `num_envs` envs. Everything is stored time-major, (H, N, ...),
in tensors allocated once; `compute_gae` runs one vectorized pass over time (H iterations, never
a loop over envs).
"""

from __future__ import annotations

import torch


class RolloutBuffer:
    """Raw observations, actions and the old policy's outputs for one rollout."""

    def __init__(self, horizon: int, num_envs: int, obs_dim: int, act_dim: int,
                 device: torch.device, per_sample_std: bool = False) -> None:
        """`per_sample_std`: keep each sample's log-std too (a network whose log-std differs
        per sample: darlei/rl/limbs.py over a shared batch of bodies)."""
        self.horizon, self.num_envs = horizon, num_envs
        z = dict(device=device, dtype=torch.float32)
        self.obs = torch.zeros(horizon, num_envs, obs_dim, **z)
        self.actions = torch.zeros(horizon, num_envs, act_dim, **z)
        self.mu = torch.zeros(horizon, num_envs, act_dim, **z)
        self.log_std = torch.zeros(horizon, num_envs, act_dim, **z) if per_sample_std else None
        self.neglogp = torch.zeros(horizon, num_envs, **z)
        self.values = torch.zeros(horizon, num_envs, **z)
        self.rewards = torch.zeros(horizon, num_envs, **z)
        self.raw_rewards = torch.zeros(horizon, num_envs, **z)
        self.progress = torch.zeros(horizon, num_envs, **z)
        self.dones = torch.zeros(horizon, num_envs, **z)
        self.advantages = torch.zeros(horizon, num_envs, **z)
        self.returns = torch.zeros(horizon, num_envs, **z)

    def compute_gae(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        """Fill `advantages` and `returns` from rewards, values and dones.

        `rewards[t]` already holds any timeout bootstrap (gamma * V(final obs)); `dones[t]` = 1
        when the episode ended at step t (fall or time limit), which cuts the value chain.
        """
        gae_adv(self.rewards, self.values, self.dones, last_values, gamma, lam,
                out=self.advantages)
        torch.add(self.advantages, self.values, out=self.returns)


def gae_adv(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor,
            last_values: torch.Tensor, gamma: float, lam: float,
            out: torch.Tensor | None = None) -> torch.Tensor:
    """GAE(gamma, lambda) advantages of (H, N) rollouts; `last_values` is V of the obs after."""
    out = torch.empty_like(rewards) if out is None else out
    adv = torch.zeros_like(last_values)
    next_values = last_values
    for t in range(rewards.shape[0] - 1, -1, -1):
        not_done = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_values * not_done - values[t]
        adv = delta + gamma * lam * not_done * adv
        out[t] = adv
        next_values = values[t]
    return out

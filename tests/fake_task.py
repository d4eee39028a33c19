"""A tiny batched task with the LocomotionTask API, for fast unit tests of the trainer.

N point masses on a strip: each must move along +x (towards a far target) while staying within
|y| < 1. Leaving the strip terminates the episode with a death reward; the time limit truncates
it. Like the real task, envs that end are reset inside `step`, `obs` is the new episode's first
observation and `info["final_obs"]` holds the pre-reset one. It is real dynamics (not a mock): a
policy that pushes along +x earns a clearly higher reward than a random one.
"""

from __future__ import annotations

import torch

from darlei.seeding import derive_seed


class PointMassTask:
    """N 2-D point masses pushed by a force in [-1, 1]^2 (same API as LocomotionTask)."""

    obs_dim = 5
    act_dim = 2

    def __init__(self, num_envs: int = 16, seed: int = 0, episode_length: int = 50,
                 device: str | torch.device = "cpu", dt: float = 0.1) -> None:
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.episode_length = episode_length
        self.dt = dt
        self.unstable_resets = 0
        self._gen = torch.Generator(device="cpu").manual_seed(derive_seed(seed, "fake_task"))
        self.pos = torch.zeros(num_envs, 2)
        self.vel = torch.zeros(num_envs, 2)
        self.steps = torch.zeros(num_envs, dtype=torch.int64)

    def foot_force_columns(self) -> None:
        """No feet (darlei/tasks/base.py)."""
        return None

    def _reset_ids(self, ids: torch.Tensor) -> None:
        k = int(ids.numel())
        self.pos[ids] = (torch.rand(k, 2, generator=self._gen) - 0.5) * 0.4
        self.vel[ids] = 0.0
        self.steps[ids] = 0

    def _obs(self) -> torch.Tensor:
        phase = (self.steps.float() / self.episode_length).unsqueeze(1)
        return torch.cat([self.pos[:, 1:2] * 2.0, self.vel, self.pos[:, 0:1] * 0.1, phase], 1)

    def reset(self) -> torch.Tensor:
        self._reset_ids(torch.arange(self.num_envs))
        return self._obs()

    def step(self, actions: torch.Tensor):
        a = actions.clamp(-1.0, 1.0)
        self.vel = 0.8 * self.vel + a
        old_x = self.pos[:, 0].clone()
        self.pos = self.pos + self.vel * self.dt
        self.steps += 1
        progress = (self.pos[:, 0] - old_x) / self.dt
        reward = progress + 0.5 - 0.05 * (a * a).sum(1)
        terminated = self.pos[:, 1].abs() > 1.0
        reward = torch.where(terminated, torch.full_like(reward, -2.0), reward)
        truncated = (self.steps >= self.episode_length) & ~terminated
        final_obs = self._obs()
        done = terminated | truncated
        if bool(done.any()):
            self._reset_ids(done.nonzero().squeeze(1))
        info = {"final_obs": final_obs, "progress": progress,
                "unstable": torch.zeros(self.num_envs, dtype=torch.bool)}
        return self._obs(), reward.float(), terminated, truncated, info

    def close(self) -> None:
        """Nothing to free; present for API parity."""

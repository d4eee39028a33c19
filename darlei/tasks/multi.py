"""Several bodies in one batch: one task of the task contract made of one task per body.

A network over limbs (darlei/rl/limbs.py) takes bodies of different sizes in one batch, so one
PPO update learns from all of them (the brain example, docs/brain.md). `MultiBodyTask` puts the
bodies' tasks side by side: env rows [0, n_0) are body 0's, the next n_1 body 1's, and so on.
Observations are padded with zeros to the widest body's and carry the body's index in one more,
last column; actions are as wide as the widest body's, and each body reads its own first
columns. Each step steps every body's task once (one batched simulator call per body: a loop
over bodies, never over envs).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from darlei.errors import ConfigError
from darlei.tasks.tokens import TokenLayout


class MultiBodyTask:
    """The tasks of several bodies as one batched task (see the module docstring)."""

    def __init__(self, tasks: Sequence[Any]) -> None:
        if len(tasks) < 2:
            raise ConfigError("a shared batch needs at least two bodies' tasks")
        devices = {str(t.device) for t in tasks}
        dts = {round(t.dt, 12) for t in tasks}
        if len(devices) > 1 or len(dts) > 1:
            raise ConfigError("the bodies of a shared batch must share the device and the "
                              "control step")
        self.tasks = tuple(tasks)
        self.device = tasks[0].device
        self.dt = tasks[0].dt
        self.num_envs = sum(t.num_envs for t in tasks)
        self.obs_dim = max(t.obs_dim for t in tasks) + 1
        self.act_dim = max(t.act_dim for t in tasks)
        self._rows = []
        start = 0
        for t in tasks:
            self._rows.append(slice(start, start + t.num_envs))
            start += t.num_envs
        body = torch.cat([torch.full((t.num_envs,), float(i)) for i, t in enumerate(tasks)])
        self._body = body.to(self.device)

    @property
    def unstable_resets(self) -> int:
        return sum(t.unstable_resets for t in self.tasks)

    def token_layouts(self, max_joints: int = 2, max_limbs: int | None = None
                      ) -> tuple[TokenLayout, ...]:
        """One token layout per body, in row order (the network pads them alike)."""
        return tuple(lay for t in self.tasks for lay in t.token_layouts(max_joints, max_limbs))

    def foot_force_columns(self) -> None:
        """None: the feet's columns differ between the bodies (no behaviour descriptor)."""
        return None

    def _pad(self, parts: Sequence[torch.Tensor]) -> torch.Tensor:
        out = torch.zeros(self.num_envs, self.obs_dim, dtype=torch.float32, device=self.device)
        for rows, x in zip(self._rows, parts, strict=True):
            out[rows, :x.shape[1]] = x
        out[:, -1] = self._body
        return out

    def reset(self) -> torch.Tensor:
        return self._pad([t.reset() for t in self.tasks])

    def begin_training(self) -> None:
        for t in self.tasks:
            begin = getattr(t, "begin_training", None)
            if begin is not None:
                begin()

    def step(self, actions: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        if actions.shape != (self.num_envs, self.act_dim):
            raise ValueError(f"actions must be ({self.num_envs}, {self.act_dim}), got "
                             f"{tuple(actions.shape)}")
        outs = [t.step(actions[rows, :t.act_dim])
                for t, rows in zip(self.tasks, self._rows, strict=True)]
        obs = self._pad([o[0] for o in outs])
        reward, terminated, truncated = (torch.cat([o[k] for o in outs]) for k in (1, 2, 3))
        info = {"final_obs": self._pad([o[4]["final_obs"] for o in outs]),
                "progress": torch.cat([o[4]["progress"] for o in outs]),
                "unstable": torch.cat([o[4]["unstable"] for o in outs])}
        return obs, reward, terminated, truncated, info

    def rows(self, body: int) -> slice:
        """The env rows of body `body`."""
        return self._rows[body]

    def close(self) -> None:
        for t in self.tasks:
            t.close()

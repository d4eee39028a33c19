"""The behaviour descriptor of a trained creature: how it walked, as a fixed-length vector.

Novelty search compares creatures by what they do, not by their genome, so the descriptor must
mean the same for every body. It has DESCRIPTOR_SIZE = MAX_FEET + 1 entries:

- the contact frequency of each foot (the share of env steps on which its contact force
  exceeds CONTACT_FORCE_N), over the fitness window (the last `train.fitness_window` env steps
  of training), sorted from the most to the least used foot and padded with zeros to MAX_FEET
  (the limb limit), so a two-legged and a six-legged walker compare slot by slot;
- the mean displacement of the torso towards the target (m) per episode, over the episodes that
  ended in the fitness window (the integral of the task's `info["progress"]` speed times `dt`
  over each episode; an episode cut by `task.random_episode_start` counts from its first step).

Foot forces are read from the observation columns the task names (`Task.foot_force_columns`,
darlei/tasks/base.py; the locomotion task's layout is in darlei/tasks/observation.py), in the
observation that ended the step (`info["final_obs"]`, so a reset env counts the step it
actually took). A task without feet (as the fake tasks of the tests) gets zero contact
frequencies. The stored form
(JSON text) and its parser are in darlei/contracts/behaviour.py, which needs no torch.
"""

from __future__ import annotations

import math
from collections import deque

import torch

from darlei.contracts.behaviour import MAX_FEET
from darlei.tasks.base import Task

CONTACT_FORCE_N = 1.0
"""A foot touches the ground on a step when its contact force exceeds this (N)."""


class BehaviourMeter:
    """Collects the descriptor's signals step by step: a few tensor ops per step and no
    device-to-host copy, so it adds no synchronisation to a GPU rollout."""

    def __init__(self, task: Task, window_steps: int, device: torch.device) -> None:
        self.num_envs = int(task.num_envs)
        self.dt = float(task.dt)
        self.feet = task.foot_force_columns()
        self.window: deque[torch.Tensor] = deque(maxlen=max(1, window_steps))
        """Per step: contacts of each foot (summed over envs), displacement of the episodes that
        ended on it (summed), and how many ended."""
        self.displacement = torch.zeros(self.num_envs, dtype=torch.float64, device=device)

    def step(self, final_obs: torch.Tensor, progress: torch.Tensor, done: torch.Tensor) -> None:
        """One env step of every env: the observations that ended it, its progress, its dones."""
        parts = []
        if self.feet is not None:
            cols, scale = self.feet
            force = final_obs[:, cols].to(torch.float64) / scale
            parts.append((force > CONTACT_FORCE_N).sum(0).to(torch.float64))
        self.displacement += progress.to(torch.float64) * self.dt
        ended = done.to(torch.float64)
        parts.append(torch.stack(((self.displacement * ended).sum(), ended.sum())))
        self.window.append(torch.cat(parts))
        self.displacement *= 1.0 - ended

    def descriptor(self) -> tuple[float, ...]:
        """The DESCRIPTOR_SIZE numbers over the window (NaN displacement if no episode ended
        in it)."""
        if not self.window:
            return (0.0,) * MAX_FEET + (math.nan,)
        total = torch.stack(tuple(self.window)).sum(0).tolist()
        *contacts, disp_sum, ended = total
        steps = len(self.window) * self.num_envs
        freqs = sorted((c / steps for c in contacts), reverse=True)
        freqs = (freqs + [0.0] * MAX_FEET)[:MAX_FEET]
        return (*freqs, disp_sum / ended if ended > 0 else math.nan)

"""The task contract: what every batched task gives the trainer (as sim/base.py is for physics).

A task holds `num_envs` copies of one creature in one or more simulated worlds and is stepped
all at once; everything crossing this contract is a torch tensor of shape (num_envs, ...) on
`device`, and nothing loops over envs in Python.

- `reset() -> obs`: every env at the start of an episode; (N, obs_dim) float32.
- `step(actions) -> obs, reward, terminated, truncated, info`: actions are (N, act_dim) in
  [-1, 1] (clamped by the task). `reward` is (N,) float32; `terminated` (a fall: the value of
  the next state is 0) and `truncated` (the time limit, or a world that blew up: the value is
  bootstrapped) are (N,) bool and never both set. Envs that end are reset inside `step`: the
  returned `obs` of such an env is the first observation of its new episode, computed from the
  state actually applied, and `info["final_obs"]` (N, obs_dim) holds the observation that
  ended the old one. `info["progress"]` (N,) is the speed towards the target (m/s) of the
  step; `info["unstable"]` (N,) bool marks envs whose world blew up and was reset.
- `dt`: simulated seconds per control step; `foot_force_columns()`: where the observation holds
  the feet's contact forces (None: nowhere), read by the behaviour descriptor.
- `unstable_resets`: the number of envs reset so far because their simulation blew up (the
  trainer reports it; a task raises SimulationError when it happens too often).
- `close()`: release the simulator.
- `begin_training()` (optional): called once by the trainer after its first `reset()`. The
  locomotion task draws each env's episode clock uniformly from [0, episode_length) there
  (`task.random_episode_start`), so episodes end out of step and the fitness window samples
  every phase of an episode; evaluations, `darlei play` and films call only `reset()` and so
  see whole episodes.

`tests/fake_task.py` is a tiny task with this contract for fast tests of the trainer.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch


@runtime_checkable
class Task(Protocol):
    """A batched task; see the module docstring for the contract."""

    num_envs: int
    """Parallel envs."""
    obs_dim: int
    """Width of an observation."""
    act_dim: int
    """Width of an action (one per motor)."""
    device: torch.device
    """Where the tensors of `reset` and `step` live."""
    unstable_resets: int
    """Envs reset so far because their world blew up."""
    dt: float
    """Seconds of simulated time per control step."""

    def foot_force_columns(self) -> tuple[slice, float] | None:
        """(the observation columns of each foot's |force|, the scale they were multiplied by),
        or None for a task without feet or whose observation holds the full foot wrench: what
        the behaviour descriptor (darlei/rl/behaviour.py) reads foot contacts from."""
        ...

    def reset(self) -> torch.Tensor: ...

    def step(self, actions: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]: ...

    def close(self) -> None: ...

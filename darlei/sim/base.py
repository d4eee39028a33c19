"""The batched-physics protocol that every backend implements.

One object holds N worlds of one compiled MuJoCo model. Everything above this layer (the task,
PPO) sees only torch tensors of shape (N, ...) on `device` and never loops over worlds.

Contract:

- `qpos`, `qvel`, `ctrl` are live state tensors: writing `ctrl` sets the controls of the next
  `step`; `qpos`/`qvel` are read after a step, and written only through `set_state` (which also
  recomputes the derived quantities of those worlds).
- `sensordata`, `xpos` (body positions) and `xquat` (body orientations, w-x-y-z) describe the
  state reached by the last `step` or `set_state` (positions and velocities current, as after
  `mj_step1`), so a task computes observations and rewards from the state actually applied.
- `step(nstep)` advances every world by `nstep` physics steps and returns a (N,) bool tensor of
  the worlds that went bad during the call (a MuJoCo error or warning, a NaN, or a velocity above
  the backend's limit). Their state is meaningless until the caller resets them.
- `set_state(ids, qpos, qvel)` overwrites the listed worlds (ids: (k,) int64) and zeroes their
  controls; other worlds are untouched.

Addition (CPU backend, `make_physics(..., current_outputs=False)`): a caller that reads only
qpos, qvel and acceleration-stage sensors (force, torque: these lag one substep in every mode,
as after `mj_step`) may let sensordata, xpos and xquat describe the state before the last
substep, exactly as MjData does after a plain `mj_step`; that saves the final position and
velocity stages (~10 % of the CPU step). The locomotion task asks for this. Backends that
keep their outputs current satisfy such callers as well, so they may ignore the flag.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import mujoco
import torch


@runtime_checkable
class BatchedPhysics(Protocol):
    """N worlds of one model, stepped together; see the module docstring for the contract."""

    model: mujoco.MjModel
    """The host model (sizes, names, ranges); per-world copies live inside the backend."""
    num_worlds: int
    device: torch.device

    @property
    def qpos(self) -> torch.Tensor:
        """(N, nq) joint positions."""
        ...

    @property
    def qvel(self) -> torch.Tensor:
        """(N, nv) joint velocities."""
        ...

    @property
    def ctrl(self) -> torch.Tensor:
        """(N, nu) controls applied by the next step (writable in place)."""
        ...

    @property
    def sensordata(self) -> torch.Tensor:
        """(N, nsensordata) sensor readings at the current state."""
        ...

    @property
    def xpos(self) -> torch.Tensor:
        """(N, nbody, 3) body frame positions in the world."""
        ...

    @property
    def xquat(self) -> torch.Tensor:
        """(N, nbody, 4) body frame orientations (w, x, y, z)."""
        ...

    def step(self, nstep: int) -> torch.Tensor:
        """Advance all worlds by nstep physics steps; (N,) bool of worlds that went unstable."""
        ...

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite the state of worlds `ids` and recompute their derived quantities."""
        ...

    def close(self) -> None:
        """Release threads and device memory."""
        ...

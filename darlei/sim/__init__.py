"""Batched physics backends behind one protocol (`darlei.sim.base.BatchedPhysics`).

The CPU backend is always available; the Warp backend is imported only when asked for, so that
a machine without mujoco_warp (or without a GPU) never pays for it.
"""

from __future__ import annotations

import importlib.util

import mujoco
import torch

from darlei.errors import ConfigError
from darlei.sim.base import BatchedPhysics

BACKENDS = ("cpu", "warp", "auto")


def _warp_usable() -> bool:
    if not torch.cuda.is_available():
        return False
    try:
        import mujoco_warp  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: str) -> str:
    """The concrete backend for a config value: 'auto' is 'warp' with CUDA and mujoco_warp."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown physics backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if backend == "auto":
        return "warp" if _warp_usable() else "cpu"
    if backend == "warp" and importlib.util.find_spec("mujoco_warp") is None:
        raise ConfigError("backend 'warp' needs mujoco_warp: pip install 'darlei[warp]'")
    return backend


def make_physics(model: mujoco.MjModel, num_worlds: int, *, backend: str = "cpu",
                 nthread: int = 0, max_velocity: float = 100.0,
                 device: str | torch.device | None = None,
                 current_outputs: bool = True) -> BatchedPhysics:
    """N worlds of `model` on the chosen backend.

    nthread applies to the CPU backend only; so does current_outputs=False, which lets the CPU
    backend leave sensordata/xpos/xquat one substep behind (see darlei.sim.mujoco_cpu) for
    callers that read only qpos, qvel and acceleration-stage sensors. Other backends ignore it
    and keep their outputs current, which such callers accept too.
    """
    name = resolve_backend(backend)
    if name == "warp":
        from darlei.sim.mujoco_warp import WarpPhysics

        return WarpPhysics(model, num_worlds, max_velocity=max_velocity, device=device)
    from darlei.sim.mujoco_cpu import CpuPhysics

    return CpuPhysics(model, num_worlds, nthread=nthread, max_velocity=max_velocity,
                      current_outputs=current_outputs)

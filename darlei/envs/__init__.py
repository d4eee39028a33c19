"""darlei as a library for other learners: its batched task behind gymnasium's API.

`make_vec_env(body, num_envs, world)` gives a `gymnasium.vector.VectorEnv` over the same task
darlei trains on (vector.py), `LocomotionEnv` one env of it (single.py). Importing this package
registers both with gymnasium as `darlei/Locomotion-v0` (registration.py), so
`gymnasium.make("darlei/Locomotion-v0", body=..., world=...)` and `gymnasium.make_vec(...,
num_envs=64)` work (or, without importing it first, the id "darlei.envs:darlei/Locomotion-v0").
The env modules (torch, MuJoCo) load on first use. Needs gymnasium >= 1.1
(`pip install 'darlei[gym]'`); docs/gymnasium.md.
"""

from __future__ import annotations

import importlib
from typing import Any

from darlei.envs.registration import ENV_ID, register

register()

_WHERE = {"LocomotionVectorEnv": "darlei.envs.vector", "make_vec_env": "darlei.envs.vector",
          "LocomotionEnv": "darlei.envs.single"}

__all__ = ["ENV_ID", "LocomotionEnv", "LocomotionVectorEnv", "make_vec_env", "register"]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'darlei.envs' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)

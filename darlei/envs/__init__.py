"""darlei as a library for other learners: its batched task behind gymnasium's vector API.

`make_vec_env(num_envs, body, world)` gives a `gymnasium.vector.VectorEnv` over the same task
darlei trains on (vector.py); importing this package also registers it with gymnasium as
`darlei/Locomotion-v0`, so `gymnasium.make_vec("darlei/Locomotion-v0", num_envs=64,
vectorization_mode="vector_entry_point", body=..., world=...)` works (or, without importing
it first, the id "darlei.envs:darlei/Locomotion-v0"). Needs gymnasium >= 1.1
(`pip install 'darlei[gym]'`); docs/gymnasium.md.
"""

from __future__ import annotations

import gymnasium

from darlei.envs.vector import LocomotionVectorEnv, make_vec_env

ENV_ID = "darlei/Locomotion-v0"
"""The id registered with gymnasium."""


def register() -> None:
    """Register ENV_ID with gymnasium's registry (once; importing this package does it)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, vector_entry_point="darlei.envs.vector:make_vec_env",
                           disable_env_checker=True)


register()

__all__ = ["ENV_ID", "LocomotionVectorEnv", "make_vec_env", "register"]

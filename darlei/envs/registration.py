"""darlei's ids in gymnasium's registry; this module imports gymnasium and nothing heavier.

gymnasium (1.x) loads no plugins through package entry points: a package registers its envs
when it is imported. `import darlei.envs` does it always; `import darlei` does it when gymnasium
is already imported (it never imports gymnasium itself: `import darlei` stays free of NumPy).
"""

from __future__ import annotations

import gymnasium

ENV_ID = "darlei/Locomotion-v0"
"""The id registered with gymnasium: `gymnasium.make` gives one env (`darlei.envs.single`),
`gymnasium.make_vec` the batched VectorEnv (`darlei.envs.vector`)."""


def register() -> None:
    """Register ENV_ID with gymnasium's registry (once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="darlei.envs.single:LocomotionEnv",
                           vector_entry_point="darlei.envs.vector:make_vec_env",
                           disable_env_checker=True)

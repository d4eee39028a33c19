"""The `ridge` world: a low box across the walking line, `task.ridge.distance` metres ahead.

Importing this module registers the world; darlei imports it through the entry point
`darlei.worlds: ridge = darlei_ridge.world` in this package's pyproject.toml.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from darlei.config.checks import Checks
from darlei.registry import WORLDS, Entry
from darlei.worlds.base import World


@dataclass(frozen=True)
class RidgeConfig:
    distance: float = 2.0
    """Metres from the start to the ridge."""
    height: float = 0.05
    """Its height (m)."""

    def __post_init__(self) -> None:
        Checks(self, "task.world_options").positive("distance", "height")


class RidgeWorld(World):
    name = "ridge"

    def __init__(self, task_config, seed, device) -> None:
        self.opts = task_config.world_options

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        spec.worldbody.add_geom(name="ridge", type=mujoco.mjtGeom.mjGEOM_BOX,
                                pos=[self.opts.distance, 0.0, self.opts.height / 2],
                                size=[0.1, 3.0, self.opts.height / 2])


WORLDS.add(Entry("ridge", RidgeWorld, "a low ridge across the walking line", RidgeConfig,
                 info={"kind": "evolution", "obs_size": lambda task_config: 0}))

"""The hurdles world itself: only `add_to` is overridden, so the task, reward and episode ends
are the flat world's; the bars are static boxes the creature must step over (or fall at)."""

from __future__ import annotations

import mujoco

from darlei.worlds.base import World


class HurdlesWorld(World):
    name = "hurdles"

    def __init__(self, task_config, seed: int, device) -> None:
        self.opts = task_config.world_options  # a HurdlesConfig

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        half = self.opts.height / 2
        for i in range(self.opts.count):
            spec.worldbody.add_geom(name=f"hurdle/{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                    pos=[(i + 1) * self.opts.spacing, 0.0, half],
                                    size=[0.05, 2.0, half], rgba=[0.8, 0.3, 0.2, 1.0])

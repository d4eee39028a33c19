"""The `hurdles` world: low bars across the walking line; importing this module registers it.

darlei imports it through this package's entry point (`darlei.worlds: hurdles =
darlei_hurdles`) whenever a config names a world, including where configs are only checked
(`darlei config`, a report), so it stays light: the config dataclass and the registration need
no torch or MuJoCo; the world itself (`darlei_hurdles.world`) is imported when one is built.
"""

from __future__ import annotations

from dataclasses import dataclass

from darlei import WORLDS, ConfigError, Entry


@dataclass(frozen=True)
class HurdlesConfig:
    """The knobs, set as `task.hurdles.<knob>` (YAML or `--set`) when `task.world=hurdles`."""

    count: int = 3
    """Hurdles ahead of the start."""
    spacing: float = 1.5
    """Metres between hurdles (the first is `spacing` from the start)."""
    height: float = 0.04
    """Their height (m): low enough for a small creature to step over."""

    def __post_init__(self) -> None:
        if self.count < 0:
            raise ConfigError(f"task.hurdles.count must be >= 0, got {self.count}")
        for name in ("spacing", "height"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"task.hurdles.{name} must be > 0, got {getattr(self, name)}")


def build(task_config, seed: int, device):
    """The world for one training (torch and MuJoCo are imported here, not above)."""
    from darlei_hurdles.world import HurdlesWorld

    return HurdlesWorld(task_config, seed, device)


WORLDS.add(Entry("hurdles", build, "low bars across the walking line", HurdlesConfig,
                 info={"kind": "evolution", "obs_size": lambda task_config: 0}))

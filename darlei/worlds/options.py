"""The knobs of darlei's own worlds, each world's config dataclass (docs/worlds.md).

They sit apart from the worlds' classes because a config is checked wherever it is read (the
report, `darlei config`), and that must not import torch or MuJoCo; `darlei.worlds.registry`
names which world takes which. In YAML and `--set` they are reached under the world's name:
`task.variable.terrain_length=80` (docs/config.md). The section name in messages is filled in
by the reader (`task.<world>.`)."""

from __future__ import annotations

from dataclasses import dataclass

from darlei.config.checks import Checks

TERRAIN_TYPES = ("hills", "steps", "rubble")
"""Obstacle kinds `terrain_types` may name (DERL's curve_slope, steps, rugged_square)."""


@dataclass(frozen=True)
class VariableConfig:
    """DERL's variable terrain and the worlds built on its machinery (manipulation, obstacle,
    escape_bowl): corridors, their terrain seed, the edges and the height map."""

    terrain_instances: int = 64
    """Corridors drawn from the seed and laid side by side in one model; each env that resets
    lands on one drawn at random (escape_bowl: bowls, at most 16)."""
    terrain_seed: int = -1
    """The seed the terrain instances are drawn from; -1: the run's `seed`, so every creature
    of a run, its retrainings and its evaluations meet the same corridors (RunConfig.
    training_task)."""
    terrain_length: float = 60.0
    """Full length (m) of a corridor along +x, its start box included (DERL's VT: 100 m; a
    1000-step episode at 2 m/s covers 33 m, and up to 28 m every obstacle fits, so the part
    walked is laid out as DERL's; docs/worlds.md)."""
    terrain_width: float = 12.0
    """Full width (m) of a corridor (DERL's VT: 100 m)."""
    terrain_start_flat: float = 3.0
    """Half-length (m) of the flat start box centred on the spawn point (DERL: 3)."""
    terrain_types: tuple[str, ...] = TERRAIN_TYPES
    """Obstacle kinds drawn, uniformly, for each obstacle slot (empty: flat corridor)."""
    edge_margin: float = 1.0
    """An episode ends when the torso comes this close (m) to a side or the back edge
    (terminated) or to the far end (truncated) of its corridor (DERL: 1)."""
    height_map_extent: tuple[float, float, float, float] = (1.0, 4.0, 4.0, 4.0)
    """The height map's reach (m) behind, ahead, right and left of the torso (DERL's)."""
    height_map_resolution: float = 0.25
    """Points per side of the height map as a fraction of DERL's (1.0: DERL's 30 x 47 = 1410
    points; 0.25: 11 x 19 = 209; 0: no height map), docs/worlds.md."""

    def __post_init__(self) -> None:
        c = Checks(self, "task.world_options")
        c.at_least(1, "terrain_instances")
        c.at_most(4096, "terrain_instances")
        c.at_least(-1, "terrain_seed")
        c.positive("terrain_length", "terrain_width")
        c.at_least(0, "terrain_start_flat", "edge_margin")
        c.each_at_least(0, "height_map_extent")
        c.within(0, 1, "height_map_resolution")
        c.distinct("terrain_types")
        for i, kind in enumerate(self.terrain_types):
            if kind not in TERRAIN_TYPES:
                c.fail(f"terrain_types[{i}]", f"one of {', '.join(TERRAIN_TYPES)}", kind)
        if self.terrain_length <= 2 * self.terrain_start_flat + 2 * self.edge_margin:
            c.fail("terrain_length", "> 2 x (terrain_start_flat + edge_margin) "
                   f"({2 * (self.terrain_start_flat + self.edge_margin):g})", self.terrain_length)
        if self.terrain_width <= 2 * self.edge_margin:
            c.fail("terrain_width", f"> 2 x edge_margin ({2 * self.edge_margin:g})",
                   self.terrain_width)


@dataclass(frozen=True)
class InclineConfig:
    """The 10 degree slopes (incline, push_box_incline)."""

    edge_margin: float = 1.0
    """An episode ends when the torso comes this close (m) to a side of the 20 m wide slope."""

    def __post_init__(self) -> None:
        Checks(self, "task.world_options").at_least(0, "edge_margin")

"""Worlds: what a task adds to the flat ground (docs/worlds.md).

`base` defines the hooks a world supplies to the locomotion task (model, placement, ground,
observation entries, reward terms, terminations) and the flat world; `registry` names every
world and evaluation task of `task.world` and builds it. `terrain` draws DERL's
variable-terrain corridors as height grids, `heightmap` reads such a grid in batch (the surface
MuJoCo collides with, and the heading-aligned height map a policy sees), and `variable` lays many
grids side by side in one compiled model and places envs on them; `obstacle` and `bowl` are
other grids on the same machinery, `manipulation` adds a box to it. `objects` holds the free box
or ball and DERL's reach-then-push reward; `goals`, `incline`, `exploration` and `ball` are the
other evaluation tasks. Nothing here imports the tasks.
"""

"""Worlds: what a task adds to the flat ground (docs/worlds.md).

`terrain` draws DERL's variable-terrain corridors as height grids, `heightmap` reads such a grid
in batch (the surface MuJoCo collides with, and the heading-aligned height map a policy sees),
and `variable` lays many corridors side by side in one compiled model and places envs on them.
Nothing here imports the tasks: the locomotion task uses a world through `VariableWorld`.
"""

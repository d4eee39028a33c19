"""Task configs for world tests, written with a world's knobs beside the task's own fields."""

from __future__ import annotations

import dataclasses
from typing import Any

from darlei import config as cfg
from darlei.registry import WORLDS


def task_cfg(base: cfg.TaskConfig | None = None, **fields: Any) -> cfg.TaskConfig:
    """`base` (default TaskConfig()) with `fields` set; those that are knobs of the chosen world
    (`terrain_instances=1`) go to its config, as `task.<world>.<knob>` would."""
    base = cfg.TaskConfig() if base is None else base
    world = fields.get("world", base.world)
    entry = WORLDS.get(world)
    knob_names = {f.name for f in dataclasses.fields(entry.config)} if entry.config else set()
    knobs = {k: fields.pop(k) for k in list(fields) if k in knob_names}
    data: dict[str, Any] = dict(fields)
    if knobs:
        data[world] = knobs
    return cfg.merge(base, data, "task.")

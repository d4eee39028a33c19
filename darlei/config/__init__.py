"""The one typed configuration of darlei: frozen dataclasses, presets, YAML and overrides.

A run is described by one `RunConfig`, made of sections that mirror the package layout:

- `schema.py`: the sections; their defaults are the `demo` preset, and each checks its ranges
  when built (`task.num_envs must be >= 1, got -5`), so a bad value fails where it is given.
- `presets.py`: `smoke`, `demo` (DEFAULT_PRESET) and `paper`, as changes from the defaults.
- `overrides.py`: YAML files, nested mappings and dotted `section.field=value` overrides,
  converted to each field's type (a typo is an error with a suggestion).
- `compare.py`: the field-by-field comparison behind `darlei evolve --resume`.

Everything is importable from here: `from darlei import config as cfg; cfg.preset("smoke")`.
"""

from darlei.config.compare import first_difference, leaves, show
from darlei.config.overrides import (
    dump_yaml,
    from_dict,
    from_stored,
    load_yaml,
    load_yaml_dict,
    merge,
    override,
    parse_assignment,
    plain,
    set_path,
    to_dict,
)
from darlei.config.presets import DEFAULT_PRESET, POPULATION_STEPS, PRESETS, build, preset
from darlei.config.schema import (
    ACTIVATIONS,
    BACKENDS,
    DEVICE_PATTERN,
    FALL_REFERENCES,
    FILTER_PARENT_MODES,
    FRICTION_CONES,
    INHERIT_MODES,
    LR_SCHEDULES,
    EvolutionConfig,
    MorphologyConfig,
    PPOConfig,
    RunConfig,
    TaskConfig,
    TrainConfig,
)

__all__ = [
    "ACTIVATIONS", "BACKENDS", "DEFAULT_PRESET", "DEVICE_PATTERN", "FALL_REFERENCES",
    "FILTER_PARENT_MODES", "FRICTION_CONES", "INHERIT_MODES", "LR_SCHEDULES",
    "POPULATION_STEPS", "PRESETS", "EvolutionConfig", "MorphologyConfig", "PPOConfig",
    "RunConfig", "TaskConfig", "TrainConfig", "build", "dump_yaml", "first_difference", "from_dict",
    "from_stored",
    "leaves", "load_yaml", "load_yaml_dict", "merge", "override", "parse_assignment", "plain",
    "preset", "set_path", "show", "to_dict",
]

"""The named presets: `demo` is the schema's defaults, the others are written as changes from it.

| preset | P | T | generations | envs x horizon | steps per agent | for |
|---|---|---|---|---|---|---|
| smoke | 4 | 2 | 2 | 64 x 16 | 16k | tests: about 20 s on 2 cores |
| demo | 10 | 5 | 3 | 256 x 32 | 1M | a real small evolution on a CPU (the default) |
| paper | 100 | 50 | 10 | 8192 x 16 | 30M | the DARLEI paper's setting, on GPUs |
| population | 100 | 50 | 10 | 128 x 16 | 100k | the paper's population on 2 CPU cores (issue 23) |
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from darlei.config.checks import suggest
from darlei.config.overrides import merge
from darlei.config.schema import RunConfig
from darlei.errors import ConfigError, shown

DEFAULT_PRESET = "demo"
"""The preset a command starts from when none is named; `RunConfig()` equals it."""


def _changed(**sections: dict[str, Any]) -> RunConfig:
    """The defaults with the fields of each section mapping replaced."""
    return merge(RunConfig(), sections)


def _smoke() -> RunConfig:
    return _changed(
        task={"num_envs": 64, "episode_length": 200},
        ppo={"horizon": 16, "minibatch_size": 1024},
        train={"total_steps": 16_384, "fitness_window": 4096},
        evolution={"population": 4, "tournaments_per_generation": 2, "generations": 2},
    )


def _demo() -> RunConfig:
    return RunConfig()


def _paper() -> RunConfig:
    return _changed(
        # DARLEI's scene: every agent collides with its neighbours; ground friction 1.0.
        task={"num_envs": 8192, "backend": "auto", "collisions": True, "floor_friction": 1.0},
        ppo={"horizon": 16},
        # The paper's 30M steps; DARLEI's code stopped after 201 epochs = 26.3M.
        train={"total_steps": 30_000_000},
        evolution={"population": 100, "tournaments_per_generation": 50, "generations": 10,
                   "workers": 1, "workers_per_gpu": 5},
    )


POPULATION_STEPS = 100_000
"""Env steps per agent of the `population` preset: the cheapest calibrated budget at which the
bodies' fitness spread clearly exceeds the seeds' (7.6x over 10 creatures x 3 seeds) and ranks
them as 150k does (docs/population.md)."""


def _population() -> RunConfig:
    # The paper's P, T, generations and tournament of 4, at a budget a 2-core machine can
    # afford for 600 agents; small batches (128 envs x 16) learn in fewer env steps, and the
    # fitness window is fixed so the budget calibration reads every budget off one curve.
    return _changed(
        task={"num_envs": 128},
        ppo={"horizon": 16, "minibatch_size": 1024},
        train={"total_steps": POPULATION_STEPS, "fitness_window": 50_000},
        evolution={"population": 100, "tournaments_per_generation": 50, "generations": 10},
    )


PRESETS: dict[str, Callable[[], RunConfig]] = {
    "smoke": _smoke,
    "demo": _demo,
    "paper": _paper,
    "population": _population,
}
"""Preset name -> a function that builds it."""


def preset_config(name: str) -> RunConfig:
    """The preset called `name` (`preset`, by the name `build` does not shadow)."""
    return preset(name)


def preset(name: str) -> RunConfig:
    """The preset called `name`."""
    if not isinstance(name, str):
        raise ConfigError(f"a preset is a name ({', '.join(PRESETS)}) or None, got "
                          f"{shown(name)}")
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown preset {name!r}{suggest(name, PRESETS)}") from None


def _overrides(overrides: Iterable[str]) -> list[str]:
    """The overrides as a list of 'section.field=value' strings (one string alone is one)."""
    if isinstance(overrides, str):
        return [overrides]
    try:
        given = list(overrides)
    except TypeError:
        given = [overrides]
    bad = [o for o in given if not isinstance(o, str)]
    if bad:
        raise ConfigError(f"overrides are 'section.field=value' strings, got {shown(bad[0])}")
    return given


def build(preset: str | None = None, file: str | Path | None = None,
          overrides: Iterable[str] = (), *, base: RunConfig | None = None,
          **fields: object) -> RunConfig:
    """A config: the preset (DEFAULT_PRESET when None; or `base`, a stored run's config), then
    a YAML file's fields, then dotted overrides ('ppo.horizon=16'), then `fields` (dotted
    paths written with '__': `train__total_steps=50_000`; None means not given). Every section
    checks its values as it is built, so a bad value fails here with its full name."""
    from darlei.config.overrides import load_yaml_dict, override, set_path

    config = base if base is not None else preset_config(
        DEFAULT_PRESET if preset is None else preset)
    if file is not None:
        if not isinstance(file, (str, os.PathLike)):
            raise ConfigError(f"a config file is a path, got {shown(file)}")
        config = merge(config, load_yaml_dict(file))
    config = override(config, _overrides(overrides))
    for path, value in fields.items():
        if value is not None:
            config = set_path(config, path.replace("__", "."), value)
    return config

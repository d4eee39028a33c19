"""darlei: evolve embodied agents with deep reinforcement learning in parallel simulations.

The public API (docs/api.md): build a config, sample and mutate creatures, train one, evolve a
population, open a run and read its agents, draw and film them, and step any body in any world
as a gymnasium VectorEnv; the registries and `Entry` add worlds, selection strategies, fitness
measures and executors (docs/architecture.md). Names are imported on first use, so
`import darlei` loads neither torch nor MuJoCo. (`darlei.config` is the config package;
`darlei.make_config` builds a config.)
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

__version__ = "0.1.0"

_WHERE = {
    "make_config": "darlei.api", "sample": "darlei.api", "mutate": "darlei.api",
    "body": "darlei.api", "train": "darlei.api", "evolve": "darlei.api",
    "open_run": "darlei.api", "picture": "darlei.api", "film": "darlei.api",
    "make_vec_env": "darlei.api", "Run": "darlei.api", "train_brain": "darlei.api",
    "zero_shot": "darlei.api", "NETWORKS": "darlei.registry",
    "RunConfig": "darlei.config", "TrainResult": "darlei.contracts.result",
    "TrainJob": "darlei.contracts.job", "AgentRecord": "darlei.store.records",
    "Genome": "darlei.morphology.genome",
    "WORLDS": "darlei.registry", "SELECTIONS": "darlei.registry", "FITNESS": "darlei.registry",
    "EXECUTORS": "darlei.registry", "Entry": "darlei.registry",
    "DarleiError": "darlei.errors", "ConfigError": "darlei.errors",
    "Checks": "darlei.config.checks", "World": "darlei.worlds.base",
    "Pool": "darlei.evolution.strategies",
}

__all__ = [
    "AgentRecord", "Checks", "ConfigError", "DarleiError", "EXECUTORS", "Entry", "FITNESS",
    "Genome", "NETWORKS", "Pool", "Run", "RunConfig", "SELECTIONS", "TrainJob", "TrainResult",
    "WORLDS", "World", "__version__",
    "body", "evolve", "film", "make_config", "make_vec_env", "mutate", "open_run", "picture",
    "sample", "train", "train_brain", "zero_shot",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'darlei' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


if "gymnasium" in sys.modules:  # free then; gymnasium has no plugin entry points to use instead
    importlib.import_module("darlei.envs.registration").register()

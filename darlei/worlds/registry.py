"""darlei's own worlds and evaluation tasks, registered in `darlei.registry.WORLDS`.

An *evolution* world is one creatures evolve in (DERL's flat, variable-terrain and manipulation
worlds); an *evaluation* task is one of DERL's held-out tasks that trained agents are judged on
afterwards (`evaluation_tasks()`, what `darlei evaluate` trains on). Both are selected the same
way, `task.world=<name>`, with their knobs under `task.<name>.` (darlei/worlds/options.py), and
built the same way, `make_world(cfg, seed, device)`, so the locomotion task, training,
inheritance and films treat them alike (docs/worlds.md). Each entry's `info` holds its `kind`
and `obs_size(task_config)`: the observation entries it adds after the paper's, without building
it. The builders import their world lazily: registering must not import torch or MuJoCo.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from darlei.config import TaskConfig
from darlei.registry import WORLDS, Entry
from darlei.worlds.options import InclineConfig, VariableConfig

if TYPE_CHECKING:
    import torch

    from darlei.worlds.base import World

EVOLUTION = "evolution"
EVALUATION = "evaluation"


def _height_map(cfg: TaskConfig) -> int:
    from darlei.worlds.variable import height_map_size

    return height_map_size(cfg.world_options)


def _goal(cfg: TaskConfig) -> int:
    from darlei.worlds.goals import GOAL_SIZE

    return GOAL_SIZE


def _object(cfg: TaskConfig) -> int:
    from darlei.worlds.objects import OBJECT_OBS

    return OBJECT_OBS


def _lazy(module: str, name: str):
    """A builder that imports darlei.worlds.<module> only when a world is built."""
    def build(cfg: TaskConfig, seed: int, device: torch.device) -> World:
        import importlib

        return getattr(importlib.import_module(f"darlei.worlds.{module}"), name)(cfg, seed,
                                                                                 device)
    build.__doc__ = f"darlei.worlds.{module}.{name}(cfg, seed, device)"
    return build


def _add(name: str, kind: str, build, obs_size, summary: str, config: type | None = None
         ) -> None:
    WORLDS.add(Entry(name, build, summary, config, "darlei",
                     {"kind": kind, "obs_size": obs_size}))


def _flat(cfg: TaskConfig, seed: int, device: torch.device) -> World:
    from darlei.worlds.base import FlatWorld

    return FlatWorld()


_add("flat", EVOLUTION, _flat, lambda cfg: 0, "the paper's flat ground")
_add("variable", EVOLUTION, _lazy("variable", "VariableWorld"), _height_map,
     "DERL's variable terrain: corridors of hills, steps and rubble, with a height map",
     VariableConfig)
_add("manipulation", EVOLUTION, _lazy("manipulation", "ManipulationWorld"),
     lambda cfg: _height_map(cfg) + _object(cfg),
     "DERL's MVT: variable terrain and a 0.4 m box to push to a goal", VariableConfig)
_add("patrol", EVALUATION, _lazy("goals", "PatrolWorld"), _goal,
     "walk back and forth between two goals 10 m apart")
_add("point_nav", EVALUATION, _lazy("goals", "PointNavWorld"), _goal,
     "walk to a goal drawn anywhere in a 100 x 100 m arena")
_add("obstacle", EVALUATION, _lazy("obstacle", "ObstacleWorld"), _height_map,
     "walk along +x between 4 m tall blocks, with a height map", VariableConfig)
_add("incline", EVALUATION, _lazy("incline", "InclineWorld"), lambda cfg: 0,
     "walk up a 10 degree slope", InclineConfig)
_add("push_box_incline", EVALUATION, _lazy("incline", "PushBoxInclineWorld"),
     _object, "push a 2 kg box up the 10 degree slope to a goal 72 m ahead",
     InclineConfig)
_add("exploration", EVALUATION, _lazy("exploration", "ExplorationWorld"), lambda cfg: 0,
     "visit as many 1 m cells of a 100 x 100 m arena as possible")
_add("escape_bowl", EVALUATION, _lazy("bowl", "EscapeBowlWorld"), _height_map,
     "climb out of a bumpy 100 m bowl, with a height map", VariableConfig)
_add("manipulate_ball", EVALUATION, _lazy("ball", "ManipulateBallWorld"),
     _object, "push a 20 kg ball to a goal in a walled yard")


def entry(name: str) -> Entry:
    """The registry entry of `name`; ConfigError when there is none."""
    return WORLDS.get(name)


def make_world(cfg: TaskConfig, seed: int, device: Any) -> World:
    """The world `cfg.world` names, drawn from the task seed."""
    import torch

    return entry(cfg.world).build(cfg, seed, torch.device(device))


def world_obs_size(cfg: TaskConfig) -> int:
    """Observation entries `cfg.world` adds after the paper's 12 + 3A + 2F (height map, goal
    vector, object vector), without building the world: what inheritance maps by position."""
    return entry(cfg.world).info.get("obs_size", lambda c: 0)(cfg)


def evaluation_tasks() -> tuple[str, ...]:
    """The evaluation tasks that are built, in DERL's order."""
    return tuple(e.name for e in WORLDS if e.info.get("kind") == EVALUATION)


def evolution_worlds() -> tuple[str, ...]:
    """The worlds creatures can evolve in (a plugin's world counts as one unless its entry's
    info says kind='evaluation')."""
    return tuple(e.name for e in WORLDS if e.info.get("kind", EVOLUTION) == EVOLUTION)

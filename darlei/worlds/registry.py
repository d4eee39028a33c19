"""Every world and evaluation task by its `task.world` name: how to build it, and what it is.

An *evolution* world is one creatures evolve in (DERL's flat, variable-terrain and manipulation
worlds); an *evaluation* task is one of DERL's held-out tasks that trained agents are judged on
afterwards (`evaluation_tasks()`, what `darlei evaluate` trains on). Both are selected the same
way, `task.world=<name>`, and built the same way, `make_world(cfg, seed, device)`, so the
locomotion task, training, inheritance and films treat them alike (docs/worlds.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from darlei.config import TaskConfig
from darlei.errors import ConfigError
from darlei.worlds import ball, bowl, exploration, goals, incline, manipulation, obstacle, variable
from darlei.worlds.base import FlatWorld, World
from darlei.worlds.objects import OBJECT_OBS

EVOLUTION = "evolution"
EVALUATION = "evaluation"


@dataclass(frozen=True)
class Entry:
    """One `task.world` name."""

    name: str
    kind: str
    """EVOLUTION or EVALUATION."""
    build: Callable[[TaskConfig, int, torch.device], World]
    """The world of a task config and seed, its tensors on a device."""
    obs_size: Callable[[TaskConfig], int]
    """Observation entries it adds after the paper's, without building it."""
    summary: str


def _flat(cfg: TaskConfig, seed: int, device: torch.device) -> World:
    return FlatWorld()


REGISTRY: dict[str, Entry] = {e.name: e for e in (
    Entry("flat", EVOLUTION, _flat, lambda cfg: 0, "the paper's flat ground"),
    Entry("variable", EVOLUTION, variable.VariableWorld, variable.height_map_size,
          "DERL's variable terrain: corridors of hills, steps and rubble, with a height map"),
    Entry("manipulation", EVOLUTION, manipulation.ManipulationWorld, manipulation.obs_size,
          "DERL's MVT: variable terrain and a 0.4 m box to push to a goal"),
    Entry("patrol", EVALUATION, goals.PatrolWorld, lambda cfg: goals.GOAL_SIZE,
          "walk back and forth between two goals 10 m apart"),
    Entry("point_nav", EVALUATION, goals.PointNavWorld, lambda cfg: goals.GOAL_SIZE,
          "walk to a goal drawn anywhere in a 100 x 100 m arena"),
    Entry("obstacle", EVALUATION, obstacle.ObstacleWorld, variable.height_map_size,
          "walk along +x between 4 m tall blocks, with a height map"),
    Entry("incline", EVALUATION, incline.InclineWorld, lambda cfg: 0,
          "walk up a 10 degree slope"),
    Entry("push_box_incline", EVALUATION, incline.PushBoxInclineWorld, lambda cfg: OBJECT_OBS,
          "push a 2 kg box up the 10 degree slope to a goal 72 m ahead"),
    Entry("exploration", EVALUATION, exploration.ExplorationWorld, lambda cfg: 0,
          "visit as many 1 m cells of a 100 x 100 m arena as possible"),
    Entry("escape_bowl", EVALUATION, bowl.EscapeBowlWorld, variable.height_map_size,
          "climb out of a bumpy 100 m bowl, with a height map"),
    Entry("manipulate_ball", EVALUATION, ball.ManipulateBallWorld, lambda cfg: OBJECT_OBS,
          "push a 20 kg ball to a goal in a walled yard"),
)}


def entry(name: str) -> Entry:
    """The registry entry of `name`; ConfigError when there is none."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ConfigError(f"task.world must be one of {', '.join(REGISTRY)}, got {name!r}") \
            from None


def make_world(cfg: TaskConfig, seed: int, device: torch.device) -> World:
    """The world `cfg.world` names, drawn from the task seed."""
    return entry(cfg.world).build(cfg, seed, torch.device(device))


def world_obs_size(cfg: TaskConfig) -> int:
    """Observation entries `cfg.world` adds after the paper's 12 + 3A + 2F (height map, goal
    vector, object vector), without building the world: what inheritance maps by position."""
    return entry(cfg.world).obs_size(cfg)


def evaluation_tasks() -> tuple[str, ...]:
    """The evaluation tasks that are built, in DERL's order."""
    return tuple(n for n, e in REGISTRY.items() if e.kind == EVALUATION)


def evolution_worlds() -> tuple[str, ...]:
    """The worlds creatures can evolve in."""
    return tuple(n for n, e in REGISTRY.items() if e.kind == EVOLUTION)

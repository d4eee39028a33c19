"""Each kind of extension added from outside the package, as one definition plus its
registration (docs/architecture.md), then used: a world and a fitness measure in a smoke
training, a selection strategy and an executor in a smoke evolution."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from darlei import config as cfg
from darlei.config.checks import Checks
from darlei.contracts.job import make_job
from darlei.errors import ConfigError
from darlei.evolution.engine import evolve
from darlei.evolution.strategies import Pool, fitness_of
from darlei.execution.executors import Executor, Handle, Job, Outcome
from darlei.registry import EXECUTORS, FITNESS, SELECTIONS, WORLDS, Entry
from darlei.rl.train import train
from darlei.store.db import Store
from darlei.store.records import AgentRecord
from darlei.tasks.body import quadruped_xml
from darlei.worlds.base import World

# -- a world: pillars along the walking line --------------------------------------------------


@dataclass(frozen=True)
class PillarConfig:
    count: int = 3
    """Pillars ahead of the start, one every `spacing` metres along +x."""
    spacing: float = 2.0

    def __post_init__(self) -> None:
        c = Checks(self, "task.world_options")
        c.at_least(0, "count")
        c.positive("spacing")


class PillarWorld(World):
    name = "pillars"

    def __init__(self, cfg_: cfg.TaskConfig, seed: int, device: object) -> None:
        self.opts = cfg_.world_options

    def add_to(self, spec: mujoco.MjSpec, agent: mujoco.MjModel) -> None:
        for i in range(self.opts.count):
            spec.worldbody.add_geom(name=f"pillar/{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                    pos=[(i + 1) * self.opts.spacing, 1.0, 0.5],
                                    size=[0.1, 0.1, 0.5])


# -- a fitness measure: speed, weighted ---------------------------------------------------------


@dataclass(frozen=True)
class SpeedConfig:
    weight: float = 2.0


def weighted_speed(measures: dict[str, float], options: SpeedConfig) -> float:
    return options.weight * measures["forward_speed"]


# -- a selection strategy: the k-th fittest of the window, no draw -------------------------------


@dataclass(frozen=True)
class RankConfig:
    rank: int = 0
    """0: the fittest."""


def by_rank(pool: Pool, rng: np.random.Generator, ev: cfg.EvolutionConfig) -> AgentRecord:
    ordered = sorted(pool.window, key=fitness_of, reverse=True)
    return ordered[min(ev.selection_options.rank, len(ordered) - 1)]


# -- an executor: trainings one at a time in this process ---------------------------------------


class InlineExecutor(Executor):
    """One slot; a submitted job trains at once, here; its outcome waits for `wait`."""

    def __init__(self) -> None:
        self.done: list[Outcome] = []
        self.jobs: list[str] = []

    @property
    def slots(self) -> int:
        return 1

    def free_slots(self) -> int:
        return 0 if self.done else 1

    def submit(self, job: Job) -> Handle:
        self.jobs.append(job.agent_id)
        self.done.append(Outcome(job.agent_id, "inline", True, train(job.work)))
        return Handle(job, "inline", None, 0.0)

    def wait(self, timeout: float) -> list[Outcome]:
        out, self.done = self.done, []
        return out

    def cancel(self, agent_id: str) -> bool:
        return False

    def shutdown(self) -> None:
        pass


@pytest.fixture()
def registered() -> Iterator[dict[str, InlineExecutor]]:
    made: dict[str, InlineExecutor] = {}

    def inline(config: cfg.RunConfig) -> InlineExecutor:
        made["executor"] = InlineExecutor()
        return made["executor"]

    WORLDS.add(Entry("pillars", PillarWorld, "pillars ahead", PillarConfig, "tests",
                     {"kind": "evolution", "obs_size": lambda c: 0}))
    FITNESS.add(Entry("weighted_speed", weighted_speed, "speed x weight", SpeedConfig, "tests"))
    SELECTIONS.add(Entry("by_rank", by_rank, "the k-th fittest", RankConfig, "tests"))
    EXECUTORS.add(Entry("inline", inline, "in this process", None, "tests"))
    try:
        yield made
    finally:
        for registry, name in ((WORLDS, "pillars"), (FITNESS, "weighted_speed"),
                               (SELECTIONS, "by_rank"), (EXECUTORS, "inline")):
            registry.remove(name)


SMOKE = ["train.total_steps=2048", "train.fitness_window=1024", "task.num_envs=32",
         "ppo.horizon=16", "ppo.minibatch_size=512", "train.device=cpu"]


def test_a_world_and_a_fitness_measure_from_outside_train(registered) -> None:
    config = cfg.override(cfg.preset("smoke"), [
        *SMOKE, "task.world=pillars", "task.pillars.count=2", "task.pillars.spacing=1.5",
        "train.fitness=weighted_speed", "train.weighted_speed.weight=3.0"])
    assert config.task.world_options == PillarConfig(2, 1.5)
    assert cfg.from_dict(cfg.to_dict(config)) == config  # stored and read back
    result = train(make_job(config, 0, quadruped_xml()))
    assert result.fitness_key == "weighted_speed" and math.isfinite(result.fitness)
    assert result.fitness == pytest.approx(3.0 * result.forward_speed)
    with pytest.raises(ConfigError, match="task.pillars.count must be >= 0"):
        cfg.override(config, ["task.pillars.count=-1"])


def test_a_strategy_and_an_executor_from_outside_evolve(registered, tmp_path) -> None:
    config = cfg.override(cfg.preset("smoke"), [
        *SMOKE, "evolution.population=3", "evolution.tournaments_per_generation=1",
        "evolution.generations=2", "evolution.workers=1", "evolution.selection=by_rank",
        "evolution.by_rank.rank=0"])
    evolve(tmp_path / "run", config, make_executor=EXECUTORS.get("inline").build)
    with Store.open(tmp_path / "run", readonly=True) as store:
        agents = sorted(store.agents(), key=lambda r: r.created)
        stored = store.config()
    assert stored.evolution.selection_options == RankConfig(0)
    assert registered["executor"].jobs == [a.id for a in agents]  # every training went inline
    assert [a.status for a in agents] == ["done"] * 5
    first = agents[3]
    initial = agents[:3]
    assert first.parent_id == max(initial, key=lambda r: r.fitness).id  # rank 0: the fittest


def test_a_name_taken_or_unknown_is_one_line(registered) -> None:
    with pytest.raises(ConfigError, match="registered already"):
        WORLDS.add(Entry("pillars", PillarWorld, "again"))
    with pytest.raises(ConfigError, match="evolution.selection must be one of .*by_rank"):
        cfg.override(cfg.preset("smoke"), ["evolution.selection=by_rnak"])
    with pytest.raises(ConfigError, match="--executor must be one of local, ray, inline"):
        EXECUTORS.get("remote")
    assert dataclasses.is_dataclass(WORLDS.get("pillars").config)

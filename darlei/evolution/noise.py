"""How much of a fitness is the body and how much the training's luck: retrain and compare.

`darlei noise RUN_DIR --agents best:K --seeds S` trains each chosen agent S more times, each
with a seed of its own (`derive_seed(run seed, "noise", agent, k)`), on the run's config, and
stores the results (`darlei.store.retrains`), so an interrupted measurement resumes where it
stopped. From the trainings of each agent (the run's own one and the retrains):

- the spread: mean and standard deviation of the fitness per agent;
- the tournament flip rate: draw a tournament of `participants` of the chosen agents (as the
  engine does, uniformly with replacement), and give every participant the fitness of one of
  its trainings drawn at random; the flip rate is how often that tournament's winner differs
  from the winner by the fitness the run recorded. 0 means the run's choice never depends on
  which training happened; near 1 - 1/participants means it is a lottery.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from darlei.errors import ConfigError, RunError
from darlei.evolution.executors import Executor, Job, LocalExecutor
from darlei.rl.job import TrainJob
from darlei.seeding import derive_seed, rng
from darlei.store import retrains
from darlei.store.artifacts import EngineLock
from darlei.store.db import Store
from darlei.store.records import AgentRecord

FLIP_TRIALS = 20_000
"""Tournaments drawn to estimate the flip rate (its standard error is below 0.004)."""


@dataclass(frozen=True)
class Spread:
    """The fitness of one agent over its trainings."""

    agent_id: str
    run_fitness: float
    """The fitness the run recorded (its first training)."""
    retrains: tuple[float, ...]
    """The fitness of each finished retraining."""

    @property
    def all(self) -> tuple[float, ...]:
        return (self.run_fitness, *self.retrains)

    @property
    def mean(self) -> float:
        return float(np.mean(self.all))

    @property
    def sd(self) -> float:
        """Sample standard deviation (NaN with one training)."""
        return float(np.std(self.all, ddof=1)) if len(self.all) > 1 else math.nan


def choose(records: Sequence[AgentRecord], spec: str) -> list[AgentRecord]:
    """The agents `spec` names: 'best:K' (the K fittest finished ones) or 'id,id,...'."""
    done = [r for r in records if r.status == "done" and r.fitness is not None]
    if spec.startswith("best:"):
        try:
            k = int(spec[5:])
        except ValueError:
            k = 0
        if k < 1:
            raise ConfigError(f"--agents {spec!r}: expected best:K with K >= 1")
        return sorted(done, key=lambda r: -float(r.fitness))[:k]  # type: ignore[arg-type]
    by_id = {r.id: r for r in done}
    ids = [p.strip() for p in spec.split(",") if p.strip()]
    missing = [i for i in ids if i not in by_id]
    if not ids or missing:
        raise ConfigError(f"--agents {spec!r}: no finished agent {missing[0]!r} in the run"
                          if missing else "--agents needs best:K or agent ids")
    return [by_id[i] for i in ids]


def seeds_for(run_seed: int, agent_id: str, count: int) -> list[int]:
    """The retraining seeds of one agent."""
    return [derive_seed(run_seed, "noise", agent_id, k) for k in range(1, count + 1)]


def spreads(records: Sequence[AgentRecord], rows: Sequence[retrains.Retrain]) -> list[Spread]:
    """The spread of every retrained agent, fittest (in the run) first."""
    by_id = {r.id: r for r in records}
    done: dict[str, list[float]] = {}
    for row in rows:
        if row.status == "done" and row.fitness is not None and row.agent_id in by_id:
            done.setdefault(row.agent_id, []).append(float(row.fitness))
    out = [Spread(a, float(by_id[a].fitness), tuple(f))  # type: ignore[arg-type]
           for a, f in done.items() if by_id[a].fitness is not None]
    return sorted(out, key=lambda s: -s.run_fitness)


def flip_rate(agents: Sequence[Spread], participants: int = 4, trials: int = FLIP_TRIALS,
              seed: int = 0) -> float:
    """How often a tournament's winner changes when each participant's training is redrawn."""
    if len(agents) < 2:
        return math.nan
    gen = rng(seed, "flip-rate")
    run = np.array([a.run_fitness for a in agents])
    picks = gen.integers(0, len(agents), size=(trials, participants))
    first = np.argmax(run[picks], axis=1)
    # one training per agent and trial (an agent drawn twice is one body with one training)
    redrawn = np.stack([gen.choice(np.array(a.all), size=trials) for a in agents], axis=1)
    rows = np.arange(trials)
    second = np.argmax(redrawn[rows[:, None], picks], axis=1)
    return float(np.mean(picks[rows, first] != picks[rows, second]))


def measure(run_dir: Path, spec: str, seeds: int, *, workers: int = 1,
            make_executor: Callable[[int], Executor] | None = None,
            on_event: Callable[[str], None] | None = None) -> list[Spread]:
    """Retrain the agents of `spec` with `seeds` seeds each (resuming), then their spreads.

    Holds the run's engine lock: the evolution and the measurement never write at once.
    """
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    say = on_event or (lambda line: None)
    layout = Store.require(run_dir, new=False)
    with EngineLock(layout), Store.open(run_dir) as store:
        config = store.config()
        chosen = choose(store.agents(), spec)
        pairs = [(r.id, s) for r in chosen for s in seeds_for(config.seed, r.id, seeds)]
        retrains.add_pending(store, pairs)
        todo = [(r.agent_id, r.seed) for r in retrains.read(store)
                if r.status != "done" and (r.agent_id, r.seed) in set(pairs)]
        say(f"{len(chosen)} agents x {seeds} seeds: {len(pairs) - len(todo)} done, "
            f"{len(todo)} to train")
        genomes = {r.id: r.genome_json for r in chosen}
        executor = (make_executor or (lambda w: LocalExecutor(w)))(workers)
        job_config = config
        threads = executor.threads_per_worker
        if threads:
            from darlei import config as cfg

            job_config = cfg.override(config, [f"train.torch_threads={threads}",
                                               f"task.nthread={threads}"])
        with executor:
            queue, running = list(todo), {}
            while queue or running:
                while queue and executor.free_slots() > 0:
                    agent, seed = queue.pop(0)
                    out = layout.agent_dir(agent) / "noise" / f"seed-{seed}"
                    key = f"{agent}/{seed}"
                    executor.submit(Job(key, TrainJob(config=job_config, seed=seed,
                                                      genome_json=genomes[agent], name=agent,
                                                      out_dir=str(out))))
                    running[key] = (agent, seed)
                for o in executor.wait(1.0):
                    agent, seed = running.pop(o.agent_id)
                    if o.ok:
                        retrains.record(store, agent, seed, o.result)
                        say(f"{agent} seed {seed}: fitness {o.result.fitness:.4g}")
                    else:
                        retrains.record(store, agent, seed, None, o.error)
                        say(f"{agent} seed {seed} failed: {o.error}")
        result = spreads(store.agents(), retrains.read(store))
    if not result:
        raise RunError("no retraining finished, so there is no spread to show")
    return [s for s in result if s.agent_id in genomes]

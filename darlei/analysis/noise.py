"""How noisy is a fitness: each retrained agent's spread, and the tournament flip rate.

From the trainings of each agent (the run's own one and those of `darlei noise`, in the store's
`retrains` table):

- the spread: mean and standard deviation of the fitness per agent;
- the tournament flip rate: draw a tournament of `participants` of the chosen agents (as the
  engine does, uniformly with replacement), and give every participant the fitness of one of
  its trainings drawn at random; the flip rate is how often that tournament's winner differs
  from the winner by the fitness the run recorded. 0 means the run's choice never depends on
  which training happened; near 1 - 1/participants means it is a lottery.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from darlei.seeding import rng
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain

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


def spreads(records: Sequence[AgentRecord], rows: Sequence[Retrain]) -> list[Spread]:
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



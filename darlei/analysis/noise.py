"""How noisy is a fitness: each retrained agent's spread, and the tournament flip rate.

From the trainings of each agent (the run's own one and those of `darlei noise`, in the store's
`retrains` table):

- the spread: mean and standard deviation of the fitness per agent;
- the tournament flip rate: draw a tournament of `participants` of the chosen agents (as the
  engine does, uniformly with replacement), and give every participant the fitness of one of
  its trainings drawn at random; the flip rate is how often that tournament's winner differs
  from the winner by the fitness the run recorded. 0 means the run's choice never depends on
  which training happened.
- the lottery baseline: the flip rate the same measurement gives when fitness is pure luck
  (every training of every agent an independent draw of one distribution), by a seeded
  simulation with the agents, trainings per agent and tournament size at hand. Not
  1 - 1/participants: participants are drawn with replacement, so a tournament often holds
  fewer distinct agents (with fresh trainings, 0.55, 0.61 and 0.69 for 3, 4 and 10 agents in
  4-way tournaments, `fresh_lottery`); and an agent's redrawn training is its run's one again
  with probability 1/trainings, which lowers it further.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from math import comb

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




def lottery_rate(agents: Sequence[Spread], participants: int = 4, trials: int = FLIP_TRIALS,
                 seed: int = 0) -> float:
    """The flip rate of a lottery for these agents: `flip_rate`'s measurement where, in each
    trial, every training of every agent is a new independent draw of one distribution (the
    agents keep their number of trainings)."""
    if len(agents) < 2:
        return math.nan
    gen = rng(seed, "flip-lottery")
    sizes = np.array([len(a.all) for a in agents])
    luck = gen.random((trials, len(agents), int(sizes.max())))
    picks = gen.integers(0, len(agents), size=(trials, participants))
    which = (gen.random((trials, len(agents))) * sizes).astype(int)  # the redrawn training
    rows = np.arange(trials)[:, None]
    run = luck[:, :, 0]
    redrawn = np.take_along_axis(luck, which[:, :, None], axis=2)[:, :, 0]
    first = np.argmax(run[rows, picks], axis=1)
    second = np.argmax(redrawn[rows, picks], axis=1)
    at = np.arange(trials)
    return float(np.mean(picks[at, first] != picks[at, second]))


def fresh_lottery(agents: int, participants: int = 4) -> float:
    """The lottery flip rate when the redrawn trainings are all new ones (many per agent),
    exactly: 1 - E[1/D], D the distinct agents among `participants` drawn with replacement
    (the winner of a lottery is any one of them alike)."""
    if agents < 2:
        return math.nan
    n, k = agents, participants

    def onto(d: int) -> int:  # ways k draws cover exactly d given agents
        return sum((-1) ** j * comb(d, j) * (d - j) ** k for j in range(d + 1))

    return 1.0 - sum(comb(n, d) * onto(d) / d for d in range(1, min(n, k) + 1)) / n ** k

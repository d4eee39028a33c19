"""Null models beside the run's figures: what the same schedule gives without selection.

- The aging window of each child: the done agents it could have been bred from, rebuilt from
  the records (DARLEI's window [T*G, Q): G = the child's generation - 1, Q = the agents that had
  finished training, in completion order, when the child was created, from the stored times).
- Surviving initial ancestors with random parents: the run's own schedule (its windows, its
  children, their generations, failed ones included) replayed with each child's parent drawn
  uniformly from its window instead of by tournament; per generation the median and the
  central 95 % of `runs` simulated runs (`rng(run seed, "null-ancestors")`). One surviving
  ancestor means selection only when random parents keep many.
- Random search beside fitness against mutation cycles: a random-search child has no parent,
  so every one of its agents is at 0 cycles; what compares with the evolved agents at c cycles
  is the fitness of as many fresh random bodies. The reference is the random-search run's mean
  fitness, and, at each cycle count c, the expected best of n_c random bodies (n_c: the evolved
  run's agents at c), drawn with replacement from the random-search run's fitnesses (exact,
  from the order statistics: no draw).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from darlei.analysis import frames
from darlei.seeding import rng
from darlei.store.records import AgentRecord

NULL_RUNS = 200
"""Simulated runs of a null model."""


def has_parents(records: Sequence[AgentRecord]) -> bool:
    """Whether any agent was bred from a parent in the population (random search: none)."""
    ids = {r.id for r in records}
    return any(r.parent_id is not None and r.parent_id in ids for r in records)


def windows(records: Sequence[AgentRecord], per_generation: int) -> dict[str, list[str]]:
    """Each child (an agent with a parent) -> the ids of the done agents of its aging window,
    oldest first (see module). Without stored times, or where they leave the child's parent
    out (a store written by hand), Q is the agents done among those created before the child."""
    completed = sorted((r for r in records if r.order is not None), key=lambda r: r.order)
    ends = [r.finished_at for r in completed]
    timed = all(t is not None for t in ends)
    out = {}
    for c in sorted(records, key=lambda r: r.created):
        if c.parent_id is None:
            continue
        start = per_generation * max(0, c.generation - 1)
        window: list[str] = []
        if timed and c.created_at is not None:
            q = sum(t <= c.created_at for t in ends)  # type: ignore[operator]
            window = [r.id for r in completed[start:q] if r.status == "done"]
        if c.parent_id not in window:
            q = sum(r.created < c.created for r in completed)
            window = [r.id for r in completed[start:q] if r.status == "done"]
        out[c.id] = window
    return out


@dataclass(frozen=True)
class AncestorBand:
    """Surviving initial ancestors of one generation: the run's, and random parents' range."""

    generation: int
    run: int
    """The run's own count (frames.GenerationStats.surviving_ancestors)."""
    low: float
    """2.5th percentile over the simulated runs with random parents."""
    median: float
    high: float
    """97.5th percentile."""


def random_parent_ancestors(records: Sequence[AgentRecord], per_generation: int, seed: int,
                            runs: int = NULL_RUNS) -> list[AncestorBand]:
    """Per generation, surviving initial ancestors under random parents (see module); empty
    for a run without parents or whose children have no window to draw from."""
    if not has_parents(records):
        return []
    wins = windows(records, per_generation)
    ordered = sorted(records, key=lambda r: r.created)
    index = {r.id: i for i, r in enumerate(ordered)}
    if any(not w for w in wins.values()):
        return []
    gen = rng(seed, "null-ancestors")
    root = np.tile(np.arange(len(ordered)), (runs, 1))  # runs x agents: simulated ancestor
    for c in ordered:
        if c.id in wins:
            members = np.array([index[i] for i in wins[c.id]])
            picks = members[gen.integers(0, len(members), size=runs)]
            root[:, index[c.id]] = root[np.arange(runs), picks]
    own = {s.generation: s.surviving_ancestors
           for s in frames.generation_stats(records, descriptor=lambda _: None)}
    out = []
    for g in sorted(own):
        cols = [index[r.id] for r in ordered if r.generation == g]
        counts = np.array([len(set(row)) for row in root[:, cols].tolist()])
        low, median, high = np.percentile(counts, [2.5, 50, 97.5])
        out.append(AncestorBand(g, own[g], float(low), float(median), float(high)))
    return out


@dataclass(frozen=True)
class RandomReference:
    """Random search's fitness where an evolved run's mutation cycles are drawn."""

    mean: float
    """Mean fitness of the random-search run's done agents."""
    best_of: dict[int, float]
    """Cycle count c -> the expected best of n_c fresh bodies (n_c: the evolved run's agents
    at c cycles)."""


def expected_best(values: Sequence[float], n: int) -> float:
    """E[max of n draws with replacement from `values`] (exact: sum over the order
    statistics, x_(j) times P(max = x_(j)))."""
    x = np.sort(np.asarray(values, dtype=float))
    j = np.arange(1, len(x) + 1) / len(x)
    return float(np.sum(x * (j ** n - (j - 1 / len(x)) ** n)))


def random_reference(evolved: Sequence[AgentRecord],
                     random: Sequence[AgentRecord]) -> RandomReference | None:
    """The reference random search gives the cycles figure of `evolved` (None without a
    done random-search agent)."""
    fits = [r.fitness for r in random if r.status == "done" and r.fitness is not None]
    if not fits:
        return None
    counts = frames.agents_per_cycle(evolved)
    return RandomReference(float(np.mean(fits)),
                           {c: expected_best(fits, n) for c, n in counts.items()})

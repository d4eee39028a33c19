"""A hand-made evolution with known truth, for the null models of darlei.analysis.

Every body has a true fitness; each training adds luck (normal, sd `NOISE`). The run follows
DARLEI's schedule with one worker: P initial agents, then children one at a time, each bred from
the winner of a 4-way tournament (with replacement, ties to the first drawn) over the aging
window [T*G, Q) on the stored (one training) fitness; a child's true fitness is its parent's
plus `effect`, so effect 0 is a run of neutral mutations. The parents are then retrained with
`darlei noise`'s seeds.
"""

from __future__ import annotations

import numpy as np

from darlei import config as cfg
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain, noise_seeds
from tests.results import train_result

NOISE = 0.05
P, T, GENERATIONS = 20, 10, 10


def config(seed: int = 3, population: int = P, per_generation: int = T) -> cfg.RunConfig:
    return cfg.merge(cfg.preset("smoke"), {"seed": seed, "evolution": {
        "population": population, "tournaments_per_generation": per_generation,
        "generations": GENERATIONS}})


def evolve(effect: float = 0.0, seed: int = 3, spread: float = 0.3, population: int = P,
           per_generation: int = T
           ) -> tuple[list[AgentRecord], list[Retrain], dict[str, float]]:
    """(records, retrainings of every parent with 2 seeds, true fitness by id)."""
    gen = np.random.default_rng(1000 + seed)
    true: dict[str, float] = {}
    records: list[AgentRecord] = []

    def add(i: str, parent: str | None, generation: int, mu: float) -> None:
        true[i] = mu
        n = len(records)
        records.append(AgentRecord(
            id=i, created=n, generation=generation, parent_id=parent,
            mutation=None if parent is None else ("gear", "dof")[n % 2], genome_json="{}",
            status="done", order=n, result=train_result(fitness=mu + gen.normal(0, NOISE)),
            created_at=2.0 * n, finished_at=2.0 * n + 1))

    for k in range(population):
        add(f"g{k:03d}", None, 0, 1.0 + gen.normal(0, spread))
    for k in range(per_generation * GENERATIONS):
        q = len(records)
        g = max(0, (q - population) // per_generation)
        window = records[per_generation * g:q]
        drawn = [window[int(i)] for i in gen.integers(0, len(window), size=4)]
        winner = drawn[0]
        for r in drawn[1:]:
            if r.fitness > winner.fitness:
                winner = r
        add(f"c{k:04d}", winner.id, g + 1, true[winner.id] + effect)
    parents = sorted({r.parent_id for r in records if r.parent_id is not None})
    rows = [Retrain(p, s, "done", fitness=true[p] + gen.normal(0, NOISE))
            for p in parents for s in noise_seeds(seed, p, 2)]
    return records, rows, true

"""How well evolved bodies learn other tasks: the transfer table and the learning curves.

From the store's `evaluations` table (`darlei evaluate`: each chosen agent trained from scratch
on each evaluation task, for one budget of env steps, with several seeds):

- the transfer table: agents x (task, budget), each cell the fitness reached at the end of the
  training and the learning speed (the area under the learning curve, `auc`), mean and sample
  standard deviation over the seeds;
- the learning curves: per task and budget, the fitness against env steps of each agent, the
  mean over its seeds (and their range).

An agent "learns faster" on a task when its area under the curve is larger at the same budget:
it reached higher fitness earlier (docs/evaluation.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from darlei.store.evaluations import Evaluation
from darlei.store.records import AgentRecord

Column = tuple[str, int]
"""(task, budget in env steps): one column of the transfer table."""


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if values else math.nan


def _sd(values: Sequence[float]) -> float:
    """Sample standard deviation (NaN with fewer than two values)."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


@dataclass(frozen=True)
class Cell:
    """One agent on one task at one budget, over its seeds."""

    agent_id: str
    task: str
    steps: int
    fitness: tuple[float, ...]
    """The fitness reached by each finished training."""
    auc: tuple[float, ...]
    """The area under the learning curve of each finished training."""
    failed: int = 0
    pending: int = 0

    @property
    def fitness_mean(self) -> float:
        return _mean(self.fitness)

    @property
    def fitness_sd(self) -> float:
        return _sd(self.fitness)

    @property
    def auc_mean(self) -> float:
        return _mean(self.auc)

    @property
    def auc_sd(self) -> float:
        return _sd(self.auc)


@dataclass(frozen=True)
class Transfer:
    """The transfer table: agents (fittest in the run first) x columns (task, budget)."""

    agents: tuple[str, ...]
    columns: tuple[Column, ...]
    cells: dict[tuple[str, str, int], Cell]
    """(agent, task, steps) -> its cell; absent where the agent was not evaluated."""
    run_fitness: dict[str, float]
    """Each agent's fitness in the run (on the world it evolved in)."""

    def cell(self, agent_id: str, column: Column) -> Cell | None:
        return self.cells.get((agent_id, *column))

    def leader(self, column: Column, measure: str) -> str | None:
        """The agent with the highest mean `measure` ('fitness' or 'auc') in `column`."""
        means = {a: getattr(c, f"{measure}_mean") for a in self.agents
                 if (c := self.cell(a, column)) is not None}
        means = {a: m for a, m in means.items() if math.isfinite(m)}
        return max(means, key=lambda a: means[a]) if len(means) > 1 else None


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def transfer(records: Sequence[AgentRecord], rows: Sequence[Evaluation]) -> Transfer:
    """The transfer table of the evaluations in `rows`."""
    grouped: dict[tuple[str, str, int], list[Evaluation]] = {}
    for r in rows:
        grouped.setdefault((r.agent_id, r.task, r.steps), []).append(r)
    cells = {}
    for (agent, task, steps), group in grouped.items():
        done = [r for r in group if r.status == "done"]
        cells[(agent, task, steps)] = Cell(
            agent, task, steps,
            tuple(float(r.fitness) for r in done if _finite(r.fitness)),  # type: ignore[arg-type]
            tuple(float(r.auc) for r in done if _finite(r.auc)),  # type: ignore[arg-type]
            failed=sum(r.status == "failed" for r in group),
            pending=sum(r.status == "pending" for r in group))
    fitness = {r.id: float(r.fitness) for r in records if r.fitness is not None}
    agents = sorted({a for a, _, _ in cells}, key=lambda a: (-fitness.get(a, -math.inf), a))
    order = {t: i for i, t in enumerate(dict.fromkeys(r.task for r in rows))}  # as queued
    columns = sorted({(t, s) for _, t, s in cells}, key=lambda c: (order[c[0]], c[1]))
    return Transfer(tuple(agents), tuple(columns), cells,
                    {a: fitness[a] for a in agents if a in fitness})


@dataclass(frozen=True)
class Curve:
    """One agent's learning curve on one task: the mean over its seeds, and their range."""

    agent_id: str
    env_steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: int


def mean_curve(agent_id: str, rows: Sequence[Evaluation]) -> Curve | None:
    """The mean curve of an agent's finished trainings in `rows` (one task and budget): the
    curves are put on the points of the longest one, up to where every curve reaches."""
    curves = [r.curve_points() for r in rows if r.status == "done"]
    curves = [(x, y) for x, y in curves if len(x)]
    if not curves:
        return None
    grid = max((x for x, _ in curves), key=len)
    grid = grid[grid <= min(x[-1] for x, _ in curves)]
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    return Curve(agent_id, grid, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0), len(curves))


def curves(table: Transfer, rows: Sequence[Evaluation]) -> dict[Column, list[Curve]]:
    """The curves of every column, agents in the table's order."""
    out: dict[Column, list[Curve]] = {}
    for column in table.columns:
        lines = [mean_curve(a, [r for r in rows if (r.agent_id, r.task, r.steps)
                                == (a, *column)]) for a in table.agents]
        out[column] = [c for c in lines if c is not None]
    return out


def load(run_dir: Path) -> list[Evaluation]:
    """The evaluations stored in a run, read without writing to it."""
    from darlei.store import evaluations
    from darlei.store.db import Store

    with Store.open(run_dir, readonly=True) as store:
        return evaluations.read(store)

"""Trainings of finished agents from scratch on evaluation tasks: how well do bodies transfer?

`darlei evaluate` trains chosen agents of a run on other tasks (`task.world`), each for a fixed
budget of env steps and with seeds of its own, and keeps every result in the run's store (table
`evaluations`, one row per agent, task, budget and seed index), so an interrupted evaluation
resumes and the report can show the transfer table and the learning curves. The evolution
itself never reads this table.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from darlei.contracts.result import TrainResult
from darlei.io import finite
from darlei.store.db import Store

CURVE_POINTS = 200
"""Most points of a learning curve kept in the store (a 30M-step paper training has ~230
updates; the first and the last point are always kept)."""


@dataclass(frozen=True)
class EvalKey:
    """What one evaluation training is: agent, task, budget and seed."""

    agent_id: str
    task: str
    """The evaluation task, a `task.world` name."""
    steps: int
    """The budget asked for (train.total_steps); a training ends at the first whole rollout
    past it (`env_steps`)."""
    seed_index: int
    """k of the seed `derive_seed(run seed, "evaluate", agent, task, k)`, from 0."""
    seed: int
    """The training seed."""

    @property
    def key(self) -> tuple[str, str, int, int]:
        """The row's primary key: (agent, task, steps, seed index)."""
        return (self.agent_id, self.task, self.steps, self.seed_index)


@dataclass(frozen=True)
class Evaluation:
    """One training of one agent from scratch on one evaluation task."""

    agent_id: str
    task: str
    steps: int
    seed_index: int
    seed: int
    status: str
    """'pending', 'done' or 'failed'."""
    fitness: float | None = None
    """The run's fitness measure (train.fitness) at the end of the training: the fitness
    reached."""
    auc: float | None = None
    """Learning speed: the area under the learning curve over the budget, i.e. the mean of the
    curve's fitness (mean reward per env step over the last train.fitness_window env steps)
    over every PPO update; updates are equally spaced in env steps (docs/evaluation.md)."""
    mean_reward: float | None = None
    mean_return: float | None = None
    mean_episode_length: float | None = None
    forward_speed: float | None = None
    eval_return: float | None = None
    eval_speed: float | None = None
    env_steps: int | None = None
    """Env steps trained (the budget rounded up to whole rollouts)."""
    wall_s: float | None = None
    curve: str | None = None
    """The learning curve as JSON: {"env_steps": [...], "fitness": [...]}, at most
    CURVE_POINTS points (`curve_points` reads it)."""
    finished_at: float | None = None
    """Unix time the result was stored."""
    failure: str | None = None
    """Why it failed, one line."""

    @property
    def key(self) -> tuple[str, str, int, int]:
        """The row's primary key: (agent, task, steps, seed index)."""
        return (self.agent_id, self.task, self.steps, self.seed_index)

    def curve_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(env steps, fitness) of the stored curve; empty arrays without one."""
        if not self.curve:
            return np.zeros(0), np.zeros(0)
        data = json.loads(self.curve)
        x = np.array(data["env_steps"], dtype=float)
        y = np.array([math.nan if v is None else v for v in data["fitness"]], dtype=float)
        return x, y


_COLUMNS = [f.name for f in fields(Evaluation)]
_DDL = ("CREATE TABLE IF NOT EXISTS evaluations (agent_id TEXT NOT NULL, task TEXT NOT NULL, "
        "steps INTEGER NOT NULL, seed_index INTEGER NOT NULL, seed INTEGER NOT NULL, "
        "status TEXT NOT NULL, fitness REAL, auc REAL, mean_reward REAL, mean_return REAL, "
        "mean_episode_length REAL, forward_speed REAL, eval_return REAL, eval_speed REAL, "
        "env_steps INTEGER, wall_s REAL, curve TEXT, finished_at REAL, failure TEXT, "
        "PRIMARY KEY (agent_id, task, steps, seed_index))")


def read(store: Store) -> list[Evaluation]:
    """Every evaluation in the store, in the order they were queued (none for a run that was
    never evaluated)."""
    try:
        rows = store._conn.execute("SELECT * FROM evaluations ORDER BY rowid").fetchall()
    except sqlite3.OperationalError as e:
        if "no such table" in str(e):
            return []
        raise
    return [Evaluation(**{k: row[k] for k in _COLUMNS}) for row in rows]


def add_pending(store: Store, keys: Sequence[EvalKey]) -> None:
    """Queue evaluations; those already present keep their state (and results)."""
    with store._write() as c:
        c.execute(_DDL)
        c.executemany("INSERT OR IGNORE INTO evaluations (agent_id, task, steps, seed_index, "
                      "seed, status) VALUES (?, ?, ?, ?, ?, 'pending')",
                      [(k.agent_id, k.task, k.steps, k.seed_index, k.seed) for k in keys])


def learning_curve(result: TrainResult) -> tuple[list[float], list[float]]:
    """(env steps, fitness) of every update of a training."""
    x = [float(r.get("env_steps", math.nan)) for r in result.curve]
    y = [float(r.get("fitness", math.nan)) for r in result.curve]
    return x, y


def area_under_curve(fitness: Sequence[float]) -> float | None:
    """The mean of the finite curve values (None without any)."""
    ys = [v for v in fitness if v is not None and math.isfinite(v)]
    return float(np.mean(ys)) if ys else None


def thin(n: int, most: int = CURVE_POINTS) -> list[int]:
    """At most `most` indices of range(n), evenly spread, the first and the last included."""
    if n <= most:
        return list(range(n))
    return sorted({round(i * (n - 1) / (most - 1)) for i in range(most)})


def record(store: Store, key: EvalKey, result: TrainResult | None,
           failure: str | None = None) -> None:
    """The outcome of one evaluation training: its figures and curve, or why it failed."""
    if result is None:
        values: dict[str, object] = {
            "status": "failed", "failure": " ".join((failure or "unknown").split())[:500],
            "finished_at": time.time()}
    else:
        x, y = learning_curve(result)
        keep = thin(len(x))
        curve = {"env_steps": [x[i] for i in keep], "fitness": [finite(y[i]) for i in keep]}
        values = {"status": "done", "failure": None, "fitness": finite(result.fitness),
                  "auc": area_under_curve(y), "curve": json.dumps(curve),
                  "finished_at": time.time(),
                  **{k: finite(getattr(result, k)) for k in (
                      "mean_reward", "mean_return", "mean_episode_length", "forward_speed",
                      "eval_return", "eval_speed", "env_steps", "wall_s")}}
    sets = ", ".join(f"{k} = ?" for k in values)
    with store._write() as c:
        c.execute(f"UPDATE evaluations SET {sets} WHERE agent_id = ? AND task = ? AND steps = ? "
                  "AND seed_index = ?", (*values.values(), key.agent_id, key.task, key.steps,
                                         key.seed_index))

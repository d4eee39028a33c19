"""Retrainings of finished agents with other seeds: how noisy is a fitness?

`darlei noise` trains chosen agents again, each with seeds of its own, and keeps the results in
the run's store (table `retrains`, one row per agent and seed), so that the report can show
each agent's spread and how often a tournament among them would pick another winner. The
evolution writes the extra trainings of close tournaments' winners here too
(`evolution.finalist_seeds`, seeds `derive_seed(run seed, "finalist", agent, k)`) and decides
those tournaments on them; it reads no other row.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass, fields

from darlei.contracts.result import TrainResult
from darlei.seeding import derive_seed
from darlei.store.db import Store


def noise_seeds(run_seed: int, agent_id: str, count: int) -> list[int]:
    """The seeds of an agent's first `count` retrainings by `darlei noise`:
    `derive_seed(run seed, "noise", agent, k)`, k = 1, 2, ... (a second measurement with more
    seeds keeps the first ones)."""
    return [derive_seed(run_seed, "noise", agent_id, k) for k in range(1, count + 1)]


@dataclass(frozen=True)
class Retrain:
    """One retraining of one agent."""

    agent_id: str
    """The agent trained again (its genome and the run's config)."""
    seed: int
    """The training seed used (the run's own training of the agent used another one)."""
    status: str
    """'pending', 'done' or 'failed'."""
    fitness: float | None = None
    """The same measure as the agent's fitness in the run (train.fitness)."""
    mean_reward: float | None = None
    mean_return: float | None = None
    forward_speed: float | None = None
    env_steps: int | None = None
    wall_s: float | None = None
    failure: str | None = None
    """Why it failed, one line."""


_COLUMNS = [f.name for f in fields(Retrain)]
_DDL = ("CREATE TABLE IF NOT EXISTS retrains (agent_id TEXT NOT NULL, seed INTEGER NOT NULL, "
        "status TEXT NOT NULL, fitness REAL, mean_reward REAL, mean_return REAL, "
        "forward_speed REAL, env_steps INTEGER, wall_s REAL, failure TEXT, "
        "PRIMARY KEY (agent_id, seed))")


def read(store: Store) -> list[Retrain]:
    """Every retraining in the store (none for a run that was never measured)."""
    try:
        rows = store._conn.execute("SELECT * FROM retrains ORDER BY agent_id, seed").fetchall()
    except sqlite3.OperationalError as e:
        if "no such table" in str(e):
            return []
        raise
    return [Retrain(**{k: row[k] for k in _COLUMNS}) for row in rows]


def fresh(rows: list[Retrain], run_seed: int) -> list[Retrain]:
    """The finished retrainings of `darlei noise` (by their seeds), without the evolution's
    finalist trainings: those decided tournaments, so their fitness is selected like the run's
    own, while a noise retraining is an independent draw of the body's training luck."""
    counts: dict[str, int] = {}
    for r in rows:
        counts[r.agent_id] = counts.get(r.agent_id, 0) + 1
    seeds = {a: set(noise_seeds(run_seed, a, n)) for a, n in counts.items()}
    return [r for r in rows if r.status == "done" and r.fitness is not None
            and r.seed in seeds[r.agent_id]]


def add_pending(store: Store, pairs: list[tuple[str, int]]) -> None:
    """Queue (agent, seed) retrainings; those already present keep their state."""
    with store._write() as c:
        c.execute(_DDL)
        c.executemany("INSERT OR IGNORE INTO retrains (agent_id, seed, status) "
                      "VALUES (?, ?, 'pending')", pairs)


def record(store: Store, agent_id: str, seed: int, result: TrainResult | None,
           failure: str | None = None) -> None:
    """The outcome of one retraining: its figures, or why it failed."""
    if result is None:
        values = {"status": "failed", "failure": " ".join((failure or "unknown").split())[:500]}
    else:
        d = result.to_dict()
        values = {"status": "done", "failure": None,
                  **{k: d[k] for k in ("fitness", "mean_reward", "mean_return", "forward_speed",
                                       "env_steps", "wall_s")}}
    sets = ", ".join(f"{k} = ?" for k in values)
    with store._write() as c:
        c.execute(f"UPDATE retrains SET {sets} WHERE agent_id = ? AND seed = ?",
                  (*values.values(), agent_id, seed))

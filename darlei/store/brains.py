"""The population brain's versions and probes in the run's store (evolution.brain=shared).

A brain run keeps one policy for every body (docs/brain.md). Its versions are files in the run
directory (`brain/v<k>.pt`, written atomically); table `brain_versions` says what each one is:
the version it was made from, the agent whose training was merged in, its checksum (a file that
no longer matches is damaged, and the run goes on from the last good version) and the env
steps that have flowed into it. Table `brain_probes` holds the brain's zero-shot fitness on the
run's fixed held-out bodies, one row per probed version and body.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass, fields

from darlei.store.db import Store

BRAIN_DIR = "brain"
"""The folder of the brain's version files in a run directory."""


def version_file(version: int) -> str:
    """The run-relative path of brain version `version`."""
    return f"{BRAIN_DIR}/v{version:05d}.pt"


@dataclass(frozen=True)
class BrainVersion:
    """One version of a run's population brain."""

    version: int
    """0 the fresh network, then one more for every training merged in."""
    sha256: str
    """The checksum of its file, written with it."""
    size: int
    """Its file's size in bytes."""
    base: int | None = None
    """The version the merge was applied to (None for version 0)."""
    started_from: int | None = None
    """The version the merged training started from (base minus this: trainings in flight)."""
    agent_id: str | None = None
    """The agent whose training was merged in (None for version 0)."""
    env_steps: int = 0
    """Env steps of every training merged into it, in all."""
    created_at: float = 0.0
    status: str = "ok"
    """'ok', or 'damaged' once its file failed its checksum (never used again)."""


@dataclass(frozen=True)
class BrainProbe:
    """The zero-shot fitness of one brain version on one held-out body."""

    version: int
    body: str
    """The held-out body's id (h0000, h0001, ...)."""
    status: str
    """'pending', 'done' or 'failed'."""
    fitness: float | None = None
    env_steps: int | None = None
    failure: str | None = None


_VERSION_COLUMNS = [f.name for f in fields(BrainVersion)]
_PROBE_COLUMNS = [f.name for f in fields(BrainProbe)]
_DDL = (
    "CREATE TABLE IF NOT EXISTS brain_versions (version INTEGER PRIMARY KEY, sha256 TEXT NOT "
    "NULL, size INTEGER NOT NULL, base INTEGER, started_from INTEGER, agent_id TEXT, "
    "env_steps INTEGER NOT NULL, created_at REAL NOT NULL, status TEXT NOT NULL)",
    "CREATE TABLE IF NOT EXISTS brain_probes (version INTEGER NOT NULL, body TEXT NOT NULL, "
    "status TEXT NOT NULL, fitness REAL, env_steps INTEGER, failure TEXT, "
    "PRIMARY KEY (version, body))",
)


def _rows(store: Store, sql: str) -> list[sqlite3.Row]:
    try:
        return store._conn.execute(sql).fetchall()
    except sqlite3.OperationalError as e:
        if "no such table" in str(e):
            return []
        raise


def versions(store: Store) -> list[BrainVersion]:
    """Every version in the store, oldest first (none for a run without a brain)."""
    rows = _rows(store, "SELECT * FROM brain_versions ORDER BY version")
    return [BrainVersion(**{k: row[k] for k in _VERSION_COLUMNS}) for row in rows]


def add_version(store: Store, version: BrainVersion) -> None:
    """Record a version whose file has been written."""
    with store._write() as c:
        for ddl in _DDL:
            c.execute(ddl)
        c.execute(f"INSERT INTO brain_versions ({', '.join(_VERSION_COLUMNS)}) VALUES "
                  f"({', '.join('?' for _ in _VERSION_COLUMNS)})",
                  tuple(getattr(version, k) for k in _VERSION_COLUMNS))


def mark_damaged(store: Store, version: int) -> None:
    """A version whose file is missing or fails its checksum: never used again."""
    with store._write() as c:
        c.execute("UPDATE brain_versions SET status = 'damaged' WHERE version = ?", (version,))


def probes(store: Store) -> list[BrainProbe]:
    """Every probe of the brain on the held-out bodies, by version and body."""
    rows = _rows(store, "SELECT * FROM brain_probes ORDER BY version, body")
    return [BrainProbe(**{k: row[k] for k in _PROBE_COLUMNS}) for row in rows]


def add_probes(store: Store, version: int, bodies: list[str]) -> None:
    """Queue the probes of `version` on `bodies`; those already present keep their state."""
    with store._write() as c:
        for ddl in _DDL:
            c.execute(ddl)
        c.executemany("INSERT OR IGNORE INTO brain_probes (version, body, status) VALUES "
                      "(?, ?, 'pending')", [(version, b) for b in bodies])


def record_probe(store: Store, version: int, body: str, fitness: float | None,
                 env_steps: int | None, failure: str | None = None) -> None:
    """The outcome of one probe: its zero-shot fitness, or why it failed."""
    status = "failed" if failure is not None else "done"
    with store._write() as c:
        c.execute("UPDATE brain_probes SET status = ?, fitness = ?, env_steps = ?, failure = ? "
                  "WHERE version = ? AND body = ?",
                  (status, fitness, env_steps,
                   None if failure is None else " ".join(failure.split())[:500], version, body))

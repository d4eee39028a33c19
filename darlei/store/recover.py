"""Rebuild a damaged store from what can still be read (`darlei recover RUN_DIR`).

SQLite's own `.recover` lives in the sqlite3 shell, and only in builds with the `sqlite_dbpage`
table (Debian's sqlite3 3.40, for one, fails with "SQL logic error"), so darlei carries its own:
every row that reads back (`health.readable_rows`) is copied into a new file with the original
schema, rowids and indexes. An agent whose row is lost but whose index entries survive (id,
created, order) is rebuilt from its folder: its genome from `agents/<id>/genome.json`, and, where
`agents/<id>/result.json` reads as a training result, as a done agent with that result's figures
(its completion order from the index, else after every known one in the order the result files
were written); without a result it is kept as a failed agent. So a resumed run neither reuses
its id nor its creation number, nor trains again what had finished. The damaged file is kept
beside the new one; nothing is deleted.
"""

from __future__ import annotations

import dataclasses
import json
import sqlite3
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from darlei.contracts.result import TrainResult
from darlei.errors import RunError, one_line
from darlei.store import health
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.records import STATUSES, AgentRecord, record_columns

LOST_REASON = ("its row was unreadable in the damaged store; kept by `darlei recover` from the "
               "store's indexes")
"""The failure of an agent rebuilt from index entries alone."""
_SIDE_FILES = ("-wal", "-shm")


@dataclass(frozen=True)
class TableRecovery:
    table: str
    copied: int
    """Rows read back and copied."""
    lost: int
    """Rows known (from the indexes) to exist that could not be read."""
    restored: tuple[str, ...] = ()
    """Ids of lost agents kept as failed agents (agents table only)."""
    rebuilt: tuple[str, ...] = ()
    """Ids of lost agents rebuilt as done from their result.json (agents table only)."""


@dataclass(frozen=True)
class Recovery:
    """What `recover` did."""

    db: Path
    damaged_copy: Path
    """Where the damaged file now is."""
    tables: tuple[TableRecovery, ...]

    def summary(self) -> str:
        parts = []
        for t in self.tables:
            text = f"{t.table}: {t.copied} rows copied"
            if t.lost:
                text += f", {t.lost} unreadable"
            if t.rebuilt:
                text += (f" ({len(t.rebuilt)} rebuilt as done from their result.json: "
                         f"{_ids(t.rebuilt)})")
            if t.restored:
                text += (f" ({len(t.restored)} kept as failed agents from the indexes: "
                         f"{_ids(t.restored)})")
            parts.append(text)
        return (f"recovered {self.db} ({'; '.join(parts)}); the damaged file is kept as "
                f"{self.damaged_copy}")


def recover(run_dir: Path, *, force: bool = False) -> Recovery:
    """Replace the run's store by a copy of its readable rows; RunError if nothing can be read.

    Without `force`, a store that passes SQLite's integrity check is left alone (RunError). The
    engine lock is held throughout, so no engine writes while the file is swapped.
    """
    layout = RunLayout(run_dir)
    if not layout.db.is_file():
        raise RunError(f"no run in {run_dir} (missing {layout.db.name})")
    with EngineLock(layout):
        state = health.check(layout.db)
        if state.unreadable:
            raise RunError(f"the store {layout.db} cannot be read at all ({state.unreadable}); "
                           "darlei cannot save anything from it: try `sqlite3 "
                           f"{layout.db} .recover | sqlite3 recovered.sqlite` with an sqlite3 "
                           "shell that has .recover")
        if state.ok and not force:
            raise RunError(f"the store {layout.db} passed SQLite's integrity check: nothing to "
                           "recover (--force rebuilds it anyway)")
        new = layout.db.with_name(layout.db.stem + ".recovered.sqlite")
        new.unlink(missing_ok=True)
        try:
            with closing(health.connect_readonly(layout.db)) as src, \
                    closing(sqlite3.connect(new)) as dst:
                tables = _copy(src, dst, layout)
                dst.commit()
                problems = [r[0] for r in dst.execute("PRAGMA integrity_check")]
            if problems != ["ok"]:
                raise RunError(f"the rebuilt store {new} fails SQLite's integrity check "
                               f"({one_line(problems[0])}); the damaged store is unchanged")
        except BaseException:
            new.unlink(missing_ok=True)
            raise
        kept = _free_name(layout.db.with_name(layout.db.stem + ".damaged.sqlite"))
        for suffix in _SIDE_FILES:  # a WAL beside the new file would be replayed into it
            side = layout.db.with_name(layout.db.name + suffix)
            if side.exists():
                side.replace(kept.with_name(kept.name + suffix))
        layout.db.replace(kept)
        new.replace(layout.db)
    return Recovery(layout.db, kept, tables)


def _ids(ids: tuple[str, ...]) -> str:
    return f"{', '.join(ids[:5])}{' ...' if len(ids) > 5 else ''}"


def _free_name(path: Path) -> Path:
    k = 1
    candidate = path
    while candidate.exists():
        candidate = path.with_name(f"{path.stem}-{k}{path.suffix}")
        k += 1
    return candidate


def _copy(src: sqlite3.Connection, dst: sqlite3.Connection,
          layout: RunLayout) -> tuple[TableRecovery, ...]:
    """The schema (tables and indexes), then every table's readable rows, one at a time, so a
    row that breaks a unique index (damaged content that still parses) is left out."""
    schema = src.execute("SELECT type, name, sql FROM sqlite_schema WHERE sql IS NOT NULL "
                         "ORDER BY type = 'index', rowid").fetchall()
    for _, _, sql in schema:
        dst.execute(sql)
    return tuple(_copy_table(src, dst, name, layout) for kind, name, _ in schema
                 if kind == "table")


def _insert(dst: sqlite3.Connection, table: str, values: dict[str, Any]) -> bool:
    names = ", ".join(health.quote(c) for c in values)
    marks = ", ".join("?" for _ in values)
    try:
        dst.execute(f"INSERT INTO {health.quote(table)} ({names}) VALUES ({marks})",
                    tuple(values.values()))
    except sqlite3.IntegrityError:
        return False
    return True


def _copy_table(src: sqlite3.Connection, dst: sqlite3.Connection, table: str,
                layout: RunLayout) -> TableRecovery:
    columns = [r[1] for r in src.execute(f"PRAGMA table_info({health.quote(table)})")]
    rows, lost = health.readable_rows(src, table)
    copied = [r for r in rows if (table != "agents" or r["status"] in STATUSES)
              and _insert(dst, table, {c: r[c] for c in ["rowid", *columns]})]
    restored: list[str] = []
    rebuilt: list[str] = []
    if table == "agents" and lost:
        known = health.index_rowids(src, table)
        for rowid, record in _placeholders(copied, lost, known, _population(src), layout,
                                           set(columns)):
            values = {k: v for k, v in record_columns(record).items() if k in columns}
            if _insert(dst, table, {"rowid": rowid, **values}):
                (rebuilt if record.status == "done" else restored).append(record.id)
    return TableRecovery(table, len(copied), len(rows) - len(copied) + len(lost),
                         tuple(restored), tuple(rebuilt))


def _population(src: sqlite3.Connection) -> int | None:
    """evolution.population of the stored config, if the meta table still gives it."""
    try:
        row = src.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()
        return int(yaml.safe_load(row[0])["evolution"]["population"])
    except (sqlite3.DatabaseError, yaml.YAMLError, TypeError, KeyError, ValueError):
        return None


def _placeholders(good: list[sqlite3.Row], lost: list[int], known: dict[int, dict[str, Any]],
                  population: int | None, layout: RunLayout,
                  columns: set[str]) -> list[tuple[int, AgentRecord]]:
    """Failed agents for the lost rows whose id and creation number the indexes still hold.

    Generations never decrease in creation order, so a lost agent's generation is that of the
    readable agent created just before it (generation 0 inside the initial population). One
    whose `result.json` reads is done (`_finished`); the others are failed.
    """
    by_created = sorted((r["created"], r["generation"]) for r in good
                        if r["created"] is not None and r["generation"] is not None)
    out = []
    for rowid in lost:
        entry = known.get(rowid, {})
        agent_id, created = entry.get("id"), entry.get("created")
        if not isinstance(agent_id, str) or not isinstance(created, int):
            continue
        earlier = [g for c, g in by_created if c < created]
        if population is not None and created < population:
            generation = 0
        else:
            generation = max(earlier[-1] if earlier else 0, 0 if population is None else 1)
        genome_json, parent, mutation = _genome_file(layout, agent_id)
        order = entry.get("order") if "order" in columns else None
        out.append((rowid, AgentRecord(
            id=agent_id, created=created, generation=generation, parent_id=parent,
            mutation=mutation, genome_json=genome_json, status="failed",
            order=order if isinstance(order, int) else None, failure=LOST_REASON)))
    return _finished(out, good, known, layout, columns)


def _finished(placeholders: list[tuple[int, AgentRecord]], good: list[sqlite3.Row],
              known: dict[int, dict[str, Any]], layout: RunLayout,
              columns: set[str]) -> list[tuple[int, AgentRecord]]:
    """The placeholders whose training left a readable `result.json` become done agents with
    that result's fields, finished when the file was written (its mtime).

    Their completion order is the one the store's index kept; one the index does not give (a
    result the engine had not recorded, or an index that no longer reads) comes after every
    order known, in the order the result files were written (then by creation number).
    """
    if "order" not in columns:
        return placeholders
    taken = [r["order"] for r in good if isinstance(r["order"], int)]
    taken += [e["order"] for e in known.values() if isinstance(e.get("order"), int)]
    nxt = max(taken, default=-1) + 1
    done: dict[int, AgentRecord] = {}
    for rowid, record in placeholders:
        found = _result_file(layout, record.id)
        if found is None:
            continue
        result, written = found
        done[rowid] = dataclasses.replace(
            record, status="done", failure=None, finished_at=written,
            result=dataclasses.replace(result, curve=()))
    for rowid in sorted((r for r, rec in done.items() if rec.order is None),
                        key=lambda r: (done[r].finished_at, done[r].created)):
        done[rowid] = dataclasses.replace(done[rowid], order=nxt)
        nxt += 1
    return [(rowid, done.get(rowid, record)) for rowid, record in placeholders]


def _result_file(layout: RunLayout, agent_id: str) -> tuple[TrainResult, float] | None:
    """(the agent's training result, Unix time its file was written), or None where
    `agents/<id>/result.json` is missing or does not read as a result."""
    try:
        path = layout.agent_dir(agent_id) / "result.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict):
            return None
        result = TrainResult.from_dict(data)
        if not isinstance(result.fitness, (int, float)) or isinstance(result.fitness, bool):
            return None  # a hand-edited or damaged file: nothing to rank by
        return result, path.stat().st_mtime
    except (OSError, UnicodeDecodeError, ValueError, RecursionError, RunError, TypeError):
        return None


def _genome_file(layout: RunLayout, agent_id: str) -> tuple[str, str | None, str | None]:
    """(genome JSON, parent id, mutation) from the agent's artifacts, or ('', None, None)."""
    try:
        text = layout.genome_file(agent_id).read_text(encoding="utf-8")
        data = json.loads(text)
    except (OSError, UnicodeDecodeError, ValueError, RecursionError, RunError):
        return "", None, None
    if not isinstance(data, dict):
        return "", None, None
    parent, mutation = data.get("parent_id"), data.get("mutation")
    return (text, parent if isinstance(parent, str) else None,
            mutation if isinstance(mutation, str) else None)

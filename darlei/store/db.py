"""The population store of a run: one SQLite file, written by the engine alone.

Schema (version 1):

- `meta(key, value)`: `schema_version`, `config` (the run's full RunConfig as YAML), `seed`,
  `created_at` (Unix time), `darlei_version`.
- `agents`: one row per `AgentRecord`, one column per bookkeeping field and one per field of its
  `TrainResult` (records.RESULT_COLUMNS, the curve aside), so adding a field to either adds a
  column: `open` adds the columns a store lacks.

The file is in WAL mode, so `darlei status` and the analysis read a running run while the
engine writes; every change is one transaction, so a killed engine leaves the store as it was
after the last recorded change. A completion order is assigned in the same transaction that
records the result, so two finished agents can never share an age.
"""

from __future__ import annotations

import dataclasses
import sqlite3
import time
import types
import typing
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

import darlei
from darlei import config as cfg
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError, RunError, one_line
from darlei.store import health, shm
from darlei.store.artifacts import RunLayout
from darlei.store.records import (
    RESULT_COLUMNS,
    STATUSES,
    AgentRecord,
    record_columns,
    result_columns,
    result_from_columns,
)

SCHEMA_VERSION = 1

_OWN = [f.name for f in dataclasses.fields(AgentRecord) if f.name != "result"]
"""The record's own columns; its result's follow (RESULT_COLUMNS)."""
_FIELDS = _OWN + list(RESULT_COLUMNS.values())
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(AgentRecord)
             if isinstance(f.default, (int, float)) and not isinstance(f.default, bool)}


def _sql_type(tp: Any) -> str:
    args = typing.get_args(tp) if typing.get_origin(tp) in (typing.Union, types.UnionType) else (tp,)
    base = next(a for a in args if a is not type(None))
    return {int: "INTEGER", bool: "INTEGER", float: "REAL", str: "TEXT"}[base]


_HINTS = typing.get_type_hints(TrainResult)
_TYPES = {**{name: _sql_type(tp) for name, tp in typing.get_type_hints(AgentRecord).items()
             if name != "result"},
          **{column: _sql_type(_HINTS[name]) for name, column in RESULT_COLUMNS.items()}}
_REQUIRED = ("id", "created", "generation", "parent_id", "mutation", "genome_json", "status",
             "order", "fitness", "mean_return", "mean_episode_length", "forward_speed",
             "env_steps", "train_wall_s", "failure", "attempts", "worker", "created_at",
             "started_at", "finished_at")
"""The columns of the first schema-1 store: every store darlei wrote has them (`_migrate` adds
only the newer ones, so a store without one of these was changed outside darlei)."""
_NOT_NULL = tuple(name for name, tp in typing.get_type_hints(AgentRecord).items()
                  if name != "result" and type(None) not in typing.get_args(tp))
_HOLDS = {"INTEGER": ("integer",), "REAL": ("real", "integer"), "TEXT": ("text",)}
"""SQLite storage classes a column of each declared type may hold (besides NULL)."""


def _q(name: str) -> str:
    return f'"{name}"'  # `order` is an SQL keyword


class Store:
    """The agents of one run and its config; open with `create` (new run) or `open`."""

    def __init__(self, conn: sqlite3.Connection, layout: RunLayout, readonly: bool) -> None:
        self._conn = conn
        self.layout = layout
        self.readonly = readonly

    # -- opening ------------------------------------------------------------------------------

    @classmethod
    def create(cls, run_dir: Path, config: cfg.RunConfig) -> Store:
        """A new, empty store for `config` in `run_dir`; RunError if the directory has one."""
        layout = cls.require(run_dir, new=True)
        layout.make()
        tmp = layout.db.with_name(layout.db.name + ".new")  # renamed once complete, so a kill
        _remove_db_files(tmp)                                # or a full disk never leaves half
        try:                                                 # a store under the real name
            _build(tmp, config)
        except BaseException:
            _remove_db_files(tmp)
            raise
        tmp.replace(layout.db)
        cfg.dump_yaml(config, layout.config)
        return cls(cls._connect(layout.db, readonly=False), layout, readonly=False)

    @staticmethod
    def require(run_dir: Path, *, new: bool, resume_hint: str = "resume=True") -> RunLayout:
        """The layout of `run_dir`; RunError unless it holds no run (new) or one (not new).
        `resume_hint` is how the caller's user resumes one (the Python API's `resume=True`,
        the command line's `--resume`)."""
        layout = RunLayout(run_dir)
        if new and layout.db.exists():
            raise RunError(f"{run_dir} already holds a run (resume it with {resume_hint})")
        if not new and not layout.db.is_file():
            raise RunError(f"no run in {run_dir} (missing {layout.db.name})")
        return layout

    @classmethod
    def open(cls, run_dir: Path, *, readonly: bool = False) -> Store:
        """The store of an existing run; RunError if `run_dir` has none or it is unreadable."""
        layout = cls.require(run_dir, new=False)
        try:
            conn = cls._connect(layout.db, readonly=readonly)
        except sqlite3.DatabaseError as e:
            if not health.is_damage(e):
                raise  # a full disk or a lock: the CLI says what to do
            raise _unreadable(layout, e) from None
        store = cls(conn, layout, readonly)
        try:
            _check_schema(conn, layout)
            text = store._meta("schema_version")
        except (sqlite3.DatabaseError, RunError) as e:
            conn.close()
            if isinstance(e, RunError):
                raise
            if not health.is_damage(e):
                raise
            raise _unreadable(layout, e) from None
        try:
            version = int(text)
        except ValueError:
            conn.close()
            raise _foreign(layout, f"meta.schema_version holds {text[:20]!r}, not a "
                                   "number") from None
        if version > SCHEMA_VERSION:
            conn.close()
            raise RunError(f"{layout.db} has schema {version}; this darlei reads up to "
                           f"{SCHEMA_VERSION} (upgrade darlei)")
        if not readonly:
            store._migrate()
        return store

    @staticmethod
    def _connect(path: Path, *, readonly: bool) -> sqlite3.Connection:
        if path.stat().st_size == 0:  # SQLite would take it for an empty database
            raise _foreign(RunLayout(path.parent), "a zero-byte file, not a darlei store")
        if readonly:
            conn = health.connect_readonly(path)
        else:
            shm.check_room(path)  # a full disk of small blocks: SIGBUS in SQLite's -shm
            conn = sqlite3.connect(path, timeout=10)
            try:
                conn.execute("PRAGMA journal_mode=WAL")
                shm.reserve(path)
                conn.execute("PRAGMA synchronous=NORMAL")
            except BaseException:
                conn.close()
                raise
        conn.row_factory = sqlite3.Row
        return conn

    def _migrate(self) -> None:
        """Add the columns of record fields newer than the store (NULL, or the field's number)."""
        have = {row["name"] for row in self._conn.execute("PRAGMA table_info(agents)")}
        with self._conn:
            for name in _FIELDS:
                if name not in have:
                    default = _DEFAULTS.get(name)
                    tail = f" NOT NULL DEFAULT {default!r}" if default is not None else ""
                    self._conn.execute(
                        f"ALTER TABLE agents ADD COLUMN {_q(name)} {_TYPES[name]}{tail}")

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reading ------------------------------------------------------------------------------

    @contextmanager
    def _reading(self) -> Iterator[None]:
        """A damaged page becomes a RunError that names the table and how to recover."""
        try:
            yield
        except sqlite3.DatabaseError as e:
            damaged = health.damage_error(self.layout.db, e, self.layout.run_dir)
            if damaged is None:
                raise
            raise damaged from None

    @contextmanager
    def snapshot(self) -> Iterator[Store]:
        """Several reads that see one state of the store (WAL: the engine's commits in between
        are not seen), e.g. the records and the per-status counts of `darlei status`."""
        own = not self._conn.in_transaction
        if own:
            self._conn.execute("BEGIN")
        try:
            yield self
        finally:
            if own:
                self._conn.execute("ROLLBACK")  # nothing was written

    def _meta(self, key: str) -> str:
        with self._reading():
            row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            raise RunError(f"store {self.layout.db} lacks meta key {key!r}")
        return row["value"]

    def config(self) -> cfg.RunConfig:
        """The run's stored config (its seed inside)."""
        try:
            return cfg.from_stored(yaml.safe_load(self._meta("config")) or {})
        except (yaml.YAMLError, ConfigError) as e:
            raise RunError(f"the config stored in {self.layout.db} is unreadable: {e}") from None

    def created_at(self) -> float:
        """Unix time the run was created."""
        return float(self._meta("created_at"))

    def agents(self, status: str | None = None) -> list[AgentRecord]:
        """Every agent (or those with `status`), ordered by `created`."""
        if status is not None:
            _check_status(status)
        with self._reading():
            if status is None:
                rows = self._conn.execute('SELECT * FROM agents ORDER BY "created"')
            else:
                rows = self._conn.execute(
                    'SELECT * FROM agents WHERE status = ? ORDER BY "created"', (status,))
            return [_record(row, self.layout) for row in rows]

    def agent(self, id: str) -> AgentRecord:
        with self._reading():
            row = self._conn.execute("SELECT * FROM agents WHERE id = ?", (id,)).fetchone()
        if row is None:
            raise RunError(f"no agent {id!r} in {self.layout.run_dir}")
        return _record(row, self.layout)

    def count(self) -> int:
        """Agents created so far (every status)."""
        with self._reading():
            return int(self._conn.execute("SELECT COUNT(*) FROM agents").fetchone()[0])

    def next_created(self) -> int:
        """The creation number of the next agent: one past the largest (a recovered store may
        have gaps, so not the count)."""
        with self._reading():
            row = self._conn.execute('SELECT COALESCE(MAX("created") + 1, 0) FROM agents')
            return int(row.fetchone()[0])

    def counts(self) -> dict[str, int]:
        """Agents per status (every status present, zeros included)."""
        out = dict.fromkeys(STATUSES, 0)
        with self._reading():
            rows = self._conn.execute(
                "SELECT status, COUNT(*) AS n, MIN(id) AS first FROM agents GROUP BY status")
            for row in rows:
                if row["status"] not in out:
                    raise _bad_status(row["first"], row["status"], self.layout)
                out[row["status"]] = int(row["n"])
        return out

    # -- writing (the engine) -----------------------------------------------------------------

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        if self.readonly:
            raise RunError(f"store {self.layout.db} is open read-only")
        with self._conn:
            yield self._conn

    def add(self, records: Iterable[AgentRecord]) -> None:
        """Insert new agents, all in one transaction."""
        records = list(records)
        for r in records:
            _check_status(r.status)
        marks = ", ".join("?" for _ in _FIELDS)
        names = ", ".join(_q(n) for n in _FIELDS)
        if len(records) > 100:  # an initial population: its WAL may outgrow the -shm's reserve
            shm.reserve(self.layout.db, sum(2 * len(r.genome_json) + 512 for r in records))
        with self._write() as c:
            c.executemany(f"INSERT INTO agents ({names}) VALUES ({marks})",
                          [_row(r) for r in records])

    def _update(self, c: sqlite3.Connection, id: str, values: dict[str, Any],
                where: str = "") -> None:
        sets = ", ".join(f"{_q(k)} = ?" for k in values)
        cur = c.execute(f"UPDATE agents SET {sets} WHERE id = ?{where}", (*values.values(), id))
        if cur.rowcount != 1:
            raise RunError(f"agent {id!r} cannot be updated (missing or already finished)")

    def mark_running(self, id: str, worker: str, started_at: float | None = None) -> AgentRecord:
        """A training of `id` starts on `worker`: status running, one more attempt."""
        with self._write() as c:
            c.execute('UPDATE agents SET attempts = attempts + 1 WHERE id = ?', (id,))
            self._update(c, id, {"status": "running", "worker": worker,
                                 "started_at": started_at or time.time()},
                         " AND status IN ('pending', 'running')")
        return self.agent(id)

    def mark_pending(self, id: str, *, lost: bool = False, failed: bool = False) -> AgentRecord:
        """Back to the queue; count the attempt as lost with the engine or as failed."""
        with self._write() as c:
            if lost or failed:
                column = "lost_attempts" if lost else "failed_attempts"
                c.execute(f"UPDATE agents SET {column} = COALESCE({column}, 0) + 1 WHERE id = ?",
                          (id,))
            self._update(c, id, {"status": "pending"}, " AND status IN ('pending', 'running')")
        return self.agent(id)

    def mark_done(self, id: str, result: TrainResult, finished_at: float | None = None) -> int:
        """Record a finished training; returns the agent's completion order."""
        if result.checkpoint:  # kept relative to the run directory (RunLayout.stored_path)
            result = dataclasses.replace(
                result, checkpoint=self.layout.stored_path(result.checkpoint, id))
        values: dict[str, Any] = result_columns(result)
        with self._write() as c:
            nxt = c.execute('SELECT COALESCE(MAX("order") + 1, 0) FROM agents').fetchone()[0]
            values.update(status="done", order=int(nxt), failure=None,
                          finished_at=finished_at or time.time())
            self._update(c, id, values, " AND status IN ('pending', 'running')")
        return int(nxt)

    def set_live(self, **values: int | float | str) -> None:
        """Facts of the running engine (e.g. `slots`, the trainings the executor can hold now),
        kept in meta as `live.<name>` for `darlei status`; not part of the run's result."""
        with self._write() as c:
            c.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                          [(f"live.{k}", str(v)) for k, v in values.items()])

    def live(self) -> dict[str, str]:
        """What `set_live` last wrote."""
        rows = self._conn.execute("SELECT key, value FROM meta WHERE key LIKE 'live.%'")
        return {row["key"][5:]: row["value"] for row in rows}

    def mark_failed(self, id: str, reason: str, finished_at: float | None = None) -> None:
        """The agent failed for `reason` (one line); a finished agent keeps its order."""
        line = " ".join(reason.split()) or "unknown failure"
        with self._write() as c:
            self._update(c, id, {"status": "failed", "failure": line[:500],
                                 "finished_at": finished_at or time.time()})


def _build(path: Path, config: cfg.RunConfig) -> None:
    """The new store's tables and meta rows in `path`, every page in the file itself.

    Built in rollback-journal mode (not WAL) and synced: a WAL-mode build would leave its pages
    in `path`-wal until a checkpoint at close, which a full disk makes fail silently, and the
    rename would then give the run a file without its tables. `open` switches to WAL.
    """
    cols = ", ".join(
        f"{_q(n)} {_TYPES[n]}" + (" PRIMARY KEY" if n == "id" else "") for n in _FIELDS)
    conn = sqlite3.connect(path, timeout=10)
    try:
        conn.execute("PRAGMA journal_mode=DELETE")
        conn.execute("PRAGMA synchronous=FULL")
        with conn:
            conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            conn.execute(f"CREATE TABLE agents ({cols})")
            conn.execute('CREATE UNIQUE INDEX agents_created ON agents ("created")')
            conn.execute('CREATE UNIQUE INDEX agents_order ON agents ("order")')
            conn.executemany("INSERT INTO meta VALUES (?, ?)", [
                ("schema_version", str(SCHEMA_VERSION)),
                ("config", cfg.dump_yaml(config)),
                ("seed", str(config.seed)),
                ("created_at", repr(time.time())),
                ("darlei_version", darlei.__version__),
            ])
    finally:
        conn.close()


_SIDE_SUFFIXES = ("-journal", "-wal", "-shm")


def _remove_db_files(path: Path) -> None:
    """`path` and its journal, WAL and shared-memory files, where they exist."""
    for name in (path.name, *(path.name + s for s in _SIDE_SUFFIXES)):
        path.with_name(name).unlink(missing_ok=True)


def _check_schema(conn: sqlite3.Connection, layout: RunLayout) -> None:
    """RunError unless the file holds darlei's tables, their columns with darlei's types, and
    only values of those types: what every command reads is checked once, here, so a store
    changed outside darlei is one line and not a traceback somewhere in a figure."""
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_schema WHERE type = 'table'")}
    if not tables & {"meta", "agents"}:
        shown = ", ".join(sorted(tables)[:5]) or "none"
        raise _foreign(layout, f"not a darlei store (a SQLite file whose tables are {shown})")
    for table in ("meta", "agents"):
        if table not in tables:
            raise _foreign(layout, f"table {table} missing")
    meta = {r[1] for r in conn.execute("PRAGMA table_info(meta)")}
    for column in ("key", "value"):
        if column not in meta:
            raise _foreign(layout, f"column meta.{column} missing")
    declared = {r[1]: str(r[2]).upper() for r in conn.execute("PRAGMA table_info(agents)")}
    for name in _REQUIRED:
        if name not in declared:
            raise _foreign(layout, f"column agents.{name} missing")
    present = [n for n in _FIELDS if n in declared]
    for name in present:
        if declared[name] != _TYPES[name]:
            raise _foreign(layout, f"column agents.{name} is declared {declared[name] or 'untyped'}"
                                   f", where darlei writes {_TYPES[name]}")
    wrong = {n: _wrong_values(n) for n in present}
    counts = conn.execute(f"SELECT {', '.join(f'SUM({w})' for w in wrong.values())} "
                          "FROM agents").fetchone()
    for (name, where), bad in zip(wrong.items(), counts, strict=True):
        if bad:
            row = conn.execute(f"SELECT id, typeof({_q(name)}) FROM agents WHERE {where} "
                               "LIMIT 1").fetchone()
            more = f" and {bad - 1} more" if bad > 1 else ""
            raise _foreign(layout, f"agents.{name} holds {row[1]} (agent {str(row[0])[:40]!r}"
                                   f"{more}), where darlei writes {_TYPES[name]}")


def _wrong_values(name: str) -> str:
    """An SQL condition: the column `name` holds a value of a type darlei never writes there."""
    kinds = _HOLDS[_TYPES[name]] + (() if name in _NOT_NULL else ("null",))
    return f"typeof({_q(name)}) NOT IN ({', '.join(repr(k) for k in kinds)})"


def _foreign(layout: RunLayout, what: str) -> RunError:
    return RunError(f"{layout.db}: {what}; darlei cannot read it (it was not written by darlei, "
                    "or was changed outside it): restore it from a copy or choose another run "
                    "directory")


def _check_status(status: str) -> None:
    if status not in STATUSES:
        raise RunError(f"unknown agent status {status!r} (one of {', '.join(STATUSES)})")


def _record(row: sqlite3.Row, layout: RunLayout) -> AgentRecord:
    """The record of a row; RunError for a status darlei never writes (a store edited by hand
    or damaged content that still reads)."""
    keys = row.keys()
    if row["status"] not in STATUSES:
        raise _bad_status(row["id"], row["status"], layout)
    values = {n: row[n] for n in keys}
    result = result_from_columns(values)
    if result is not None and result.checkpoint:  # absolute, for a reader anywhere
        result = dataclasses.replace(
            result, checkpoint=layout.read_path(result.checkpoint, str(values["id"])))
    return AgentRecord(**{n: values[n] for n in _OWN if n in values}, result=result)


def _row(record: AgentRecord) -> tuple[Any, ...]:
    """The column values of a record, in _FIELDS order."""
    values = record_columns(record)
    return tuple(values[n] for n in _FIELDS)


def _bad_status(agent_id: object, status: object, layout: RunLayout) -> RunError:
    shown = repr(status)[:40]
    return RunError(f"agent {agent_id!r} in {layout.db} has status {shown}, which darlei never "
                    f"writes (one of {', '.join(STATUSES)}): the store was changed outside "
                    "darlei; set the row's status to one of these")


def _unreadable(layout: RunLayout, error: BaseException) -> RunError:
    """Why a store cannot be opened: damaged (with how to recover) or not a store at all."""
    if health.is_damage(error):
        state = health.check(layout.db)
        if not state.ok and not state.unreadable:  # a SQLite file with a schema: damaged
            return state.error(layout.run_dir)
    return RunError(f"{layout.db} is not a darlei store: {one_line(error)}")

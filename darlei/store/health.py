"""Is a run's store readable? Which table is damaged, and which of its rows can still be read.

A page of a SQLite file can be damaged by a failing disk, a copy taken while the engine wrote,
or a program that wrote into the file. SQLite then answers "database disk image is malformed"
for every query that touches the page. This module names the damaged table (`PRAGMA
integrity_check(table)`), counts the rows that can still be read (by rowid ranges, splitting a
range that fails until the unreadable rows are isolated) and says how to recover. It uses plain
sqlite3 on a read-only connection, so it never changes the file it examines.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Iterator
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

from darlei.errors import RunError, one_line
from darlei.store import shm

DAMAGE_CODES = {11: "SQLITE_CORRUPT", 26: "SQLITE_NOTADB"}
"""Primary SQLite result codes that mean the file itself is damaged (not busy, full or locked)."""
_DAMAGE_TEXT = ("malformed", "not a database", "corrupt")


def is_damage(error: BaseException) -> bool:
    """Whether a sqlite3 error says the database file is damaged."""
    if not isinstance(error, sqlite3.DatabaseError):
        return False
    code = getattr(error, "sqlite_errorcode", None)  # Python >= 3.11
    if code is not None:
        return code & 0xFF in DAMAGE_CODES
    return any(text in str(error).lower() for text in _DAMAGE_TEXT)


def connect_readonly(db: Path) -> sqlite3.Connection:
    """A read-only connection (a WAL file beside it is read too, never checkpointed).

    A read-only connection to a WAL store still needs its `-shm` file, which a full disk may
    not let SQLite make ("disk I/O error") or grow (SIGBUS where the file is mapped). A store
    that is quiet (no WAL content, no engine holding the run's lock: every page is in the file
    and nothing writes) is then opened `immutable`, which reads the file alone: at once on a
    disk with under 1 MiB free, else when the ordinary open fails.
    """
    db = Path(db)
    quiet = _quiet(db)
    if quiet and _disk_full(db.parent):
        return _connect_ro(db, immutable=True)
    if not quiet and not _engine_holds(db):  # this reader may be the one to make the -shm
        shm.check_room(db)
    conn = _connect_ro(db, immutable=False)
    try:
        conn.execute("PRAGMA schema_version").fetchone()  # opens the -shm
        shm.reserve(db, least=0)
    except sqlite3.OperationalError:
        conn.close()
        if not quiet:
            raise
        return _connect_ro(db, immutable=True)
    except BaseException:
        conn.close()
        raise
    return conn


def _connect_ro(db: Path, *, immutable: bool) -> sqlite3.Connection:
    flags = "mode=ro&immutable=1" if immutable else "mode=ro"
    conn = sqlite3.connect(f"{db.resolve().as_uri()}?{flags}", uri=True, timeout=10)
    conn.row_factory = sqlite3.Row
    return conn


def _quiet(db: Path) -> bool:
    """Whether every page of the store is in its file and no engine writes it now."""
    wal = db.with_name(db.name + "-wal")
    try:
        if wal.stat().st_size > 0:
            return False
    except FileNotFoundError:
        pass
    except OSError:
        return False
    return not _engine_holds(db)


def _engine_holds(db: Path) -> bool:
    from darlei.store.artifacts import EngineLock, RunLayout

    return EngineLock(RunLayout(db.parent)).held()


def _disk_full(folder: Path) -> bool:
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 2**20


@dataclass(frozen=True)
class TableHealth:
    """The integrity of one table (its indexes included) and how many of its rows read back."""

    table: str
    ok: bool
    """Whether `PRAGMA integrity_check(table)` found nothing wrong."""
    problem: str = ""
    """The first problem SQLite reported, one line ('' when ok)."""
    readable: int | None = None
    """Rows read back (counted for damaged tables only)."""
    expected: int | None = None
    """Rows the table's indexes know of (None when no index could be read)."""


@dataclass(frozen=True)
class StoreHealth:
    """The result of `check`: every table of the store, or why the file could not be read."""

    db: Path
    tables: tuple[TableHealth, ...] = ()
    unreadable: str = ""
    """Why the file could not be opened or its schema read ('' when it could)."""
    damaged: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "damaged", tuple(t.table for t in self.tables if not t.ok))

    @property
    def ok(self) -> bool:
        return not self.unreadable and not self.damaged

    def message(self, run_dir: Path | None = None) -> str:
        """One line: what is damaged, what can still be read, and how to recover."""
        if self.ok:
            return f"the store {self.db} passed SQLite's integrity check"
        if self.unreadable:
            what = f"cannot be read at all ({self.unreadable})"
        else:
            parts = []
            for t in self.tables:
                if t.ok:
                    continue
                rows = ""
                if t.readable is not None:
                    total = f" of {t.expected}" if t.expected is not None else ""
                    rows = f"{t.readable}{total} rows readable; "
                parts.append(f"table {t.table} ({rows}{t.problem})")
            what = "is damaged: " + ", ".join(parts)
        run = Path(run_dir) if run_dir is not None else self.db.parent
        return (f"the store {self.db} {what}. Save every readable agent with `darlei recover "
                f"{run}` (or, with an sqlite3 shell that has .recover: `sqlite3 {self.db} "
                f".recover | sqlite3 recovered.sqlite`), then `darlei evolve --resume "
                f"--run-dir {run}`")

    def error(self, run_dir: Path | None = None) -> RunError:
        return RunError(self.message(run_dir))


def check(db: Path) -> StoreHealth:
    """Check every table of the store at `db` with SQLite's integrity check; never writes.

    A file SQLite calls damaged or no database is `unreadable`; an error of the machine (a
    full disk where SQLite cannot make the -shm, another program's lock) is raised, for the
    CLI to say what it is: the store may well be whole."""
    db = Path(db)
    try:
        with closing(connect_readonly(db)) as conn:
            names = [r[0] for r in conn.execute(
                "SELECT name FROM sqlite_schema WHERE type = 'table' ORDER BY name")]
            tables = tuple(_check_table(conn, name) for name in names)
    except sqlite3.DatabaseError as e:
        if _of_the_machine(e, db):
            raise
        return StoreHealth(db, unreadable=one_line(e))
    return StoreHealth(db, tables)


def _of_the_machine(error: sqlite3.DatabaseError, db: Path) -> bool:
    """Whether a read failed for the machine's reason, not the file's: another program's lock,
    or a full disk (SQLite reports the -shm it cannot make as an I/O error)."""
    code = getattr(error, "sqlite_errorcode", None)  # Python >= 3.11
    text = str(error).lower()
    primary = code & 0xFF if code is not None else (
        5 if "locked" in text else 13 if "full" in text else 10 if "disk i/o" in text else 0)
    return primary in (5, 6) or (primary in (10, 13) and _disk_full(db.parent))


def damage_error(db: Path, error: BaseException, run_dir: Path | None = None) -> RunError | None:
    """The RunError that explains `error` if it means the store is damaged, else None."""
    if not is_damage(error):
        return None
    health = check(db)
    if health.ok:  # the damage is in what the query touched but the check does not see
        return RunError(f"the store {db} gave '{one_line(error)}' though SQLite's integrity "
                        f"check passes; run `darlei recover {run_dir or db.parent}` to rebuild it")
    return health.error(run_dir)


def _check_table(conn: sqlite3.Connection, table: str) -> TableHealth:
    try:
        lines = [r[0] for r in conn.execute(f"PRAGMA integrity_check({quote(table)})")]
    except sqlite3.DatabaseError as e:
        lines = [one_line(e)]
    if lines == ["ok"]:
        return TableHealth(table, True)
    rows, _ = readable_rows(conn, table)
    known = index_rowids(conn, table)
    return TableHealth(table, False, problem=one_line(lines[0])[:200], readable=len(rows),
                       expected=len(known) if known else None)


def quote(name: str) -> str:
    """An SQL identifier, quoted."""
    return '"' + name.replace('"', '""') + '"'


def indexes(conn: sqlite3.Connection, table: str) -> list[str]:
    """Names of the table's indexes (the automatic ones of PRIMARY KEY and UNIQUE included)."""
    try:
        return [r[1] for r in conn.execute(f"PRAGMA index_list({quote(table)})")]
    except sqlite3.DatabaseError:
        return []


def index_rowids(conn: sqlite3.Connection, table: str) -> dict[int, dict[str, object]]:
    """rowid -> {indexed column: value} from every readable index of the table.

    An index lives on pages of its own, so it usually still lists the rows whose table page is
    damaged: their rowids, and the values of the indexed columns (for the agents table: id,
    created and order). An index that fails part way contributes what it read before.
    """
    out: dict[int, dict[str, object]] = {}
    for name in indexes(conn, table):
        try:
            cols = [r[2] for r in conn.execute(f"PRAGMA index_info({quote(name)})")]
        except sqlite3.DatabaseError:
            continue
        if not cols or any(c is None for c in cols):
            continue  # an index on an expression: nothing to name
        select = ", ".join(quote(c) for c in cols)
        try:
            for row in conn.execute(f"SELECT rowid, {select} FROM {quote(table)} "
                                    f"INDEXED BY {quote(name)} ORDER BY {select}"):
                out.setdefault(row[0], {}).update(zip(cols, tuple(row)[1:], strict=True))
        except sqlite3.DatabaseError:
            continue
    return out


def _max_rowid(conn: sqlite3.Connection, table: str, known: dict[int, object]) -> int:
    candidates = list(known)
    try:
        top = conn.execute(f"SELECT max(rowid) FROM {quote(table)}").fetchone()[0]
        if top is not None:
            candidates.append(int(top))
    except sqlite3.DatabaseError:
        pass
    return max(candidates, default=0)


def readable_rows(conn: sqlite3.Connection, table: str) -> tuple[list[sqlite3.Row], list[int]]:
    """(every row that reads back, in rowid order; the rowids known to exist that do not).

    Rows are read by rowid ranges from 1 to the largest rowid the table or its indexes know; a
    range whose read fails is split in halves until single rowids remain. Rowids are dense for
    darlei's tables (rows are never deleted), so the search is a few queries per damaged page.
    """
    known = index_rowids(conn, table)
    top = _max_rowid(conn, table, known)
    rows: list[sqlite3.Row] = []
    lost: list[int] = []
    for rowid, got in _ranges(conn, table, 1, top):
        if got is not None:
            rows.extend(got)
        elif not known or rowid in known:
            lost.append(rowid)
    rows.sort(key=lambda r: r["rowid"])
    return rows, lost


def _ranges(conn: sqlite3.Connection, table: str, lo: int,
            hi: int) -> Iterator[tuple[int, list[sqlite3.Row] | None]]:
    """(first rowid, rows) for each range that reads, (rowid, None) for each one that does not."""
    stack = [(lo, hi)]
    while stack:
        a, b = stack.pop()
        if a > b:
            continue
        # a range scan also steps onto the cell after its last row, so a row just before a
        # damaged page reads only by itself: single rowids are looked up with `=`
        where, args = ("rowid = ?", (a,)) if a == b else ("rowid BETWEEN ? AND ?", (a, b))
        try:
            got = conn.execute(f"SELECT rowid AS rowid, * FROM {quote(table)} WHERE {where}",
                               args).fetchall()
        except sqlite3.DatabaseError:
            if a == b:
                yield a, None
            else:
                mid = (a + b) // 2
                stack += [(mid + 1, b), (a, mid)]
            continue
        yield a, got

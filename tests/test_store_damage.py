"""A damaged store and a full disk, on real SQLite files and a real small filesystem.

A page of the agents table overwritten with garbage: `darlei status`, `evolve --resume` and
`report` say in one line which table is damaged and how to recover; `darlei recover` keeps every
agent whose row still reads, and keeps the others as failed agents from the store's indexes. A
full disk (a 256 kB tmpfs; skipped where mounting is not allowed) gives one line, exit status
75 and the command to run once space is freed; the store stays consistent and resumable.
"""

from __future__ import annotations

import errno
import os
import sqlite3
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.cli import EXIT_RESOURCE, machine_error, main
from darlei.store import health
from darlei.store.db import Store
from darlei.store.records import AgentRecord
from darlei.store.recover import LOST_REASON
from tests import disk_support
from tests.results import finished

N = 300
GENOME = '{{"id": "g{:04d}", "padding": "' + "x" * 1500 + '"}}'
"""A stand-in for a genome of realistic size (1.5 kB), so the agents table spans many pages."""


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("darlei: error: "), err
    return lines[0]


def agent(i: int) -> AgentRecord:
    done = i % 3 == 0
    return AgentRecord(id=f"g{i:04d}", created=i, generation=0 if i < 4 else 1 + i // 50,
                       parent_id=None, mutation=None, genome_json=GENOME.format(i),
                       status="done" if done else "pending", order=i // 3 if done else None,
                       result=finished(float(i)) if done else None, created_at=1.0 + i)


def make_run(path: Path) -> list[AgentRecord]:
    records = [agent(i) for i in range(N)]
    with Store.create(path, cfg.preset("smoke")) as store:
        store.add(records)
    return records


def pages_of(db: Path, table: str) -> list[int]:
    """The leaf pages of a table (SQLite's dbstat table)."""
    with sqlite3.connect(db) as conn:
        rows = conn.execute("SELECT pageno FROM dbstat WHERE name = ? AND pagetype = 'leaf' "
                            "ORDER BY pageno", (table,)).fetchall()
    conn.close()
    return [r[0] for r in rows]


def damage(db: Path, page: int) -> None:
    """Overwrite one page of the file with garbage (pages are numbered from 1)."""
    with sqlite3.connect(db) as conn:
        size = conn.execute("PRAGMA page_size").fetchone()[0]
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.close()
    with db.open("r+b") as f:
        f.seek((page - 1) * size)
        f.write(bytes([0xA5]) * size)


@pytest.fixture
def damaged(tmp_path) -> tuple[Path, list[AgentRecord]]:
    run_dir = tmp_path / "run"
    records = make_run(run_dir)
    db = run_dir / "population.sqlite"
    leaves = pages_of(db, "agents")
    assert len(leaves) > 20
    damage(db, leaves[len(leaves) // 2])
    return run_dir, records


def test_the_damage_is_real(damaged):
    run_dir, _ = damaged
    conn = sqlite3.connect(run_dir / "population.sqlite")
    with pytest.raises(sqlite3.DatabaseError, match="malformed"):
        conn.execute("SELECT * FROM agents").fetchall()
    conn.close()


def test_status_names_the_table_and_how_to_recover(damaged, capsys):
    run_dir, _ = damaged
    code, out, err = run(capsys, "status", str(run_dir))
    line = one_line(err)
    assert code == 2 and out == ""
    assert "table agents" in line and f"of {N} rows readable" in line
    assert f"darlei recover {run_dir}" in line and ".recover" in line
    assert "table meta" not in line  # only the damaged table is named


def test_resume_and_report_are_one_line(damaged, capsys):
    run_dir, _ = damaged
    for argv in (["evolve", "--resume", "--run-dir", str(run_dir), "--json"],
                 ["report", str(run_dir), "--no-thumbnails"]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and "table agents" in one_line(err), err


def test_health_counts_the_readable_rows(damaged):
    run_dir, _ = damaged
    state = health.check(run_dir / "population.sqlite")
    assert not state.ok and state.damaged == ("agents",)
    agents = next(t for t in state.tables if t.table == "agents")
    assert agents.expected == N and 0 < N - agents.readable <= 10
    assert health.check(run_dir / "population.sqlite").message().count("\n") == 0


def test_recover_keeps_every_readable_agent(damaged, capsys):
    run_dir, records = damaged
    db = run_dir / "population.sqlite"
    with health.connect_readonly(db) as conn:
        readable = {r["id"] for r in health.readable_rows(conn, "agents")[0]}
    conn.close()
    code, out, err = run(capsys, "recover", str(run_dir))
    assert code == 0, err
    assert "kept as failed agents" in out and "evolve --resume" in out
    assert health.check(db).ok and (run_dir / "population.damaged.sqlite").is_file()
    with Store.open(run_dir, readonly=True) as store:
        back = {r.id: r for r in store.agents()}
        assert store.config() == cfg.preset("smoke")
    assert len(back) == N  # none lost, none duplicated
    for r in records:
        if r.id in readable:
            assert back[r.id] == r
        else:
            lost = back[r.id]
            assert (lost.status, lost.failure, lost.created) == ("failed", LOST_REASON, r.created)
            assert lost.order == r.order  # the completion age stays taken
            assert lost.generation == r.generation or r.generation > 1
    assert run(capsys, "status", str(run_dir))[0] == 0
    # the recovered store takes writes again, as the resumed engine will make them
    with Store.open(run_dir) as store:
        store.add([agent(N)])
        assert store.count() == N + 1


def test_recover_refuses_a_healthy_store_unless_forced(tmp_path, capsys):
    run_dir = tmp_path / "run"
    records = make_run(run_dir)
    code, _, err = run(capsys, "recover", str(run_dir))
    assert code == 2 and "passed SQLite's integrity check" in one_line(err)
    assert run(capsys, "recover", str(run_dir), "--force")[0] == 0
    with Store.open(run_dir, readonly=True) as store:
        assert store.agents() == records


def test_a_damaged_meta_table_is_named(tmp_path, capsys):
    run_dir = tmp_path / "run"
    make_run(run_dir)
    db = run_dir / "population.sqlite"
    damage(db, pages_of(db, "meta")[0])
    code, _, err = run(capsys, "status", str(run_dir))
    line = one_line(err)
    assert code == 2 and "table meta" in line and "table agents" not in line


def test_a_file_that_is_not_a_store_at_all(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "population.sqlite").write_bytes(b"\x00garbage" * 1000)
    code, _, err = run(capsys, "status", str(run_dir))
    assert code == 2 and "cannot be read at all" in one_line(err)


# --- the boundary --------------------------------------------------------------------------

def test_boundary_tells_machine_errors_from_bugs(tmp_path):
    conn = sqlite3.connect(":memory:")
    with pytest.raises(sqlite3.OperationalError) as bug:
        conn.execute("SELECT * FROM no_such_table")
    assert machine_error(bug.value, []) is None  # a bug keeps its traceback
    full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "x.json"))
    message, code = machine_error(full, ["sample"])
    assert code == EXIT_RESOURCE and "free space and run the command again" in message
    assert machine_error(OSError(errno.EACCES, "denied"), []) is None
    assert machine_error(ValueError("boom"), []) is None


# --- a full disk ---------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 256 kB tmpfs; skipped where this process may not mount one."""
    with disk_support.small_disk(tmp_path, "256k") as mount:
        yield mount


def fill(disk: Path) -> Path:
    """Write a file until the disk is full; its removal frees the space."""
    filler = disk / "filler"
    with filler.open("wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError as e:
            assert e.errno == errno.ENOSPC
    return filler


def test_sample_onto_a_full_disk(small_disk, capsys):
    code, _, err = run(capsys, "sample", "--count", "30", "--preset", "smoke",
                       "--out", str(small_disk / "creatures"))
    line = one_line(err)
    assert code == EXIT_RESOURCE and "no space left" in line.lower()
    assert "free space and run the command again" in line
    # files are written whole or not at all
    for path in (small_disk / "creatures").glob("*.tmp"):
        raise AssertionError(f"half-written file left: {path}")


def test_store_writes_onto_a_full_disk(small_disk, capsys):
    run_dir, fresh = small_disk / "run", small_disk / "fresh"
    Store.create(fresh, cfg.preset("smoke")).close()  # a new run, before its initial population
    with Store.create(run_dir, cfg.preset("smoke")) as store:
        store.add([agent(0)])
        filler = fill(small_disk)
        with pytest.raises(sqlite3.OperationalError) as full:
            store.add([agent(i) for i in range(1, 2000)])  # the engine's writes are these
        message, code = machine_error(full.value, ["evolve", "--run-dir", str(run_dir)])
        assert code == EXIT_RESOURCE
        assert f"free space and run `darlei evolve --resume --run-dir {run_dir}`" in message
        assert store.count() == 1  # the failed transaction left nothing behind
    # the engine itself, resuming on the full disk: one line and the same advice
    code, _, err = run(capsys, "evolve", "--resume", "--run-dir", str(fresh), "--json")
    line = one_line(err)
    assert code == EXIT_RESOURCE, line
    assert f"free space and run `darlei evolve --resume --run-dir {fresh}`" in line
    filler.unlink()
    for path in (run_dir, fresh):
        assert health.check(path / "population.sqlite").ok
    with Store.open(run_dir) as store:  # space freed: the run takes writes again
        assert [r.id for r in store.agents()] == ["g0000"]
        store.add([agent(1)])

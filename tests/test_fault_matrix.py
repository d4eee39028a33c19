"""The machine's fault matrix: memory limits, descriptor limits, clock jumps, SIGTERM and SIGHUP,
and a full ext4 with 1 KiB blocks, each met by the real commands in subprocesses under real
limits, signals and filesystems.

Every case must end in exactly one line (`darlei: ...` on stderr, no traceback) and an exit
status that says what happened (75: the machine ran out of something; 143 and 129: the
signal), with the run resumable and no agent stored as failed: a fault of the machine is never
a fault of the body. docs/overview.md ("Configs, bad input and faults") lists the matrix.

Slow: each case starts the command line (torch, MuJoCo) several times, most train.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from darlei.store.db import Store
from tests import disk_support
from tests.disk_support import leave_free

DARLEI = [sys.executable, "-m", "darlei"]


def last_line(proc: subprocess.CompletedProcess, code: int) -> str:
    """The one line a fault ends with, checked: `code`, no traceback, nothing else said."""
    err = proc.stderr if isinstance(proc.stderr, str) else proc.stderr.decode()
    assert proc.returncode == code, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("darlei: "), err[-3000:]
    return lines[0]


def nothing_failed(run: Path) -> dict[str, int]:
    """The run's counts, checked to hold no failed agent and to pass SQLite's integrity check."""
    with sqlite3.connect(run / "population.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    with Store.open(run, readonly=True) as store:
        counts = store.counts()
        failures = [(r.id, r.failure) for r in store.agents("failed")]
    assert not failures, failures
    return counts


# --- a full ext4 with 1 KiB blocks ---------------------------------------------------------

@pytest.fixture
def small_blocks(tmp_path):
    with disk_support.ext4_disk(tmp_path, 24, 1024) as mount:
        yield mount


@pytest.mark.slow
def test_commands_that_write_the_store_on_a_full_1k_block_disk(small_blocks):
    """noise, evaluate and evolve --resume died of SIGBUS (exit 135) inside SQLite's writes on
    such a disk with 0-40 KB free; now one line and exit 75, the store intact."""
    from tests.analysis_population import write_run

    run = write_run(small_blocks / "run")
    commands = {
        "noise": ["noise", str(run), "--agents", "best:2", "--seeds", "1", "--json"],
        "evaluate": ["evaluate", str(run), "--agents", "best:1", "--tasks", "patrol",
                     "--steps", "2048", "--json"],
        "resume": ["evolve", "--resume", "--run-dir", str(run), "--json"],
    }
    for free_kib in (0, 8, 32, 96):
        filler = leave_free(small_blocks, free_kib * 1024)
        for name, argv in commands.items():
            proc = subprocess.run([*DARLEI, *argv], capture_output=True, text=True, timeout=300)
            line = last_line(proc, 75)
            assert "disk" in line and "free space" in line, (name, free_kib, line)
        filler.unlink()
    with sqlite3.connect(run / "population.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    assert subprocess.run([*DARLEI, "status", str(run)], capture_output=True,
                          timeout=120).returncode == 0
    assert os.statvfs(small_blocks).f_bavail > 0

"""The corners where a store or a render lost or stranded data (issue #22), each on real files.

A new run's store created on a nearly full disk: the run directory holds a complete store or
none (before, the store was renamed into place while its tables were still in the WAL of the
temporary name: "malformed" forever after).
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

import pytest

from darlei import config as cfg
from darlei.cli import EXIT_RESOURCE, main
from darlei.store.db import Store
from tests import disk_support


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("darlei: error: "), err
    return lines[0]


# --- a new run's store on a full disk ------------------------------------------------------

@pytest.fixture
def disk(tmp_path):
    """A 1 MiB tmpfs; skipped where this process may not mount one."""
    with disk_support.small_disk(tmp_path, "1m") as mount:
        yield mount


def leave_free(disk: Path, free: int) -> Path:
    """Fill the disk with one file until `free` bytes are left; its removal frees the space."""
    filler = disk / "filler"
    filler.unlink(missing_ok=True)
    st = os.statvfs(disk)
    with filler.open("wb") as f:
        f.write(b"\0" * max(0, st.f_bavail * st.f_frsize - free))
    return filler


def store_files(run_dir: Path) -> list[str]:
    return sorted(p.name for p in run_dir.glob("population.sqlite*")) if run_dir.exists() else []


def test_a_store_created_on_a_full_disk_is_whole_or_absent(disk):
    config = cfg.preset("smoke")
    outcomes = set()
    for k, free in enumerate(range(0, 160 * 1024, 8 * 1024)):
        run_dir = disk / f"run{k}"
        filler = leave_free(disk, free)
        try:
            Store.create(run_dir, config).close()
            outcomes.add("made")
        except (OSError, sqlite3.Error) as e:  # the full disk, as SQLite or the OS says
            assert "full" in str(e) or "No space" in str(e), e
            outcomes.add("full")
        filler.unlink()
        files = store_files(run_dir)
        if "population.sqlite" in files:  # complete: it reads, with its config
            with Store.open(run_dir, readonly=True) as store:
                assert store.config() == config and store.count() == 0
            with Store.open(run_dir) as store:  # and takes the engine's writes
                assert store.count() == 0
        else:  # nothing stranded: a new run may start here
            assert files == [], files
            Store.create(run_dir, config).close()
        for side in run_dir.glob("population.sqlite.new*"):
            raise AssertionError(f"temporary file left: {side}")
    assert outcomes == {"made", "full"}  # the sweep crossed the point where it fits


def test_evolve_on_a_nearly_full_disk_can_resume(disk, capsys):
    run_dir = disk / "run"
    filler = leave_free(disk, 100 * 1024)
    code, _, err = run(capsys, "evolve", "--preset", "smoke", "--run-dir", str(run_dir),
                       "--json")
    line = one_line(err)
    assert code == EXIT_RESOURCE, line
    filler.unlink()
    assert f"darlei evolve --resume --run-dir {run_dir}" in line
    with Store.open(run_dir, readonly=True) as store:  # the resume it advises can read it
        assert store.config().seed == cfg.preset("smoke").seed
    assert run(capsys, "status", str(run_dir))[0] == 0

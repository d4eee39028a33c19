"""Running `darlei evolve` as a subprocess and SIGKILL-ing it at a chosen point of the run, for
the tests that check a killed and resumed run equals one left alone."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from darlei.errors import RunError
from darlei.store.db import Store

DARLEI = [sys.executable, "-m", "darlei"]


def done_count(run: Path) -> int:
    """Agents done in the run's store (0 before the store exists)."""
    if not (run / "population.sqlite").exists():
        return 0
    try:
        with Store.open(run, readonly=True) as store:
            return store.counts()["done"]
    except (RunError, sqlite3.Error):
        return 0  # created but not yet initialized


def tiny_evolve(seed: int, *sets: str, generations: int = 3) -> list[str]:
    """`darlei evolve` of a small one-worker run (3 + 2 x generations agents of 2048 env
    steps); add `--run-dir`. `sets` are further section.field=value overrides."""
    fields = ("task.num_envs=32", "task.episode_length=100", "train.total_steps=2048",
              "train.fitness_window=1024", "ppo.minibatch_size=512", "evolution.population=3",
              "evolution.tournaments_per_generation=2", f"evolution.generations={generations}",
              *sets)
    return [*DARLEI, "evolve", "--preset", "smoke", "--seed", str(seed), "--workers", "1",
            "--json", *(f"--set={f}" for f in fields)]


def resume_command(run: Path, *more: str) -> list[str]:
    return [*DARLEI, "evolve", "--resume", "--run-dir", str(run), "--json", *more]


def kill_after(cmd: list[str], run: Path, done: int, *, delay: float = 0.0,
               env: dict[str, str] | None = None) -> dict[str, int]:
    """Start `cmd`, SIGKILL it `delay` s after the run has `done` agents done; the store's
    counts then. Waits for the orphaned workers to notice and exit."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    end = time.time() + 300
    while proc.poll() is None and time.time() < end and done_count(run) < done:
        time.sleep(0.1)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, err.decode()[-2000:]
    time.sleep(0.6)
    with Store.open(run, readonly=True) as store:
        return store.counts()

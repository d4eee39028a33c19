"""A training that stops reporting (its worker frozen with SIGSTOP): the engine names it after a
bounded time instead of waiting without a word, and with a job timeout it is retried.

Real worker processes and a real store; the job function is a stand-in that freezes itself
once (a real training would report every update), so each case takes seconds.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

from darlei import config as cfg
from darlei.contracts.job import TrainJob
from darlei.contracts.result import TrainResult
from darlei.evolution.engine import Snapshot, evolve
from darlei.execution.executors import LocalExecutor
from darlei.store.db import Store
from tests.results import train_result

TARGET = f"{__name__}:freezes_once"


def freezes_once(job: TrainJob, device: str | None, report: Any) -> TrainResult:
    """The first training of the run stops its own process (SIGSTOP) after one report; every
    other one, and that one's retry, finishes at once."""
    out = Path(job.out_dir or ".")
    marker = out.parent.parent / "froze"
    if not marker.exists():
        marker.write_text(str(os.getpid()))
        report(1, 2, 1.0)
        os.kill(os.getpid(), signal.SIGSTOP)
    report(2, 2, 1.0)
    return train_result(fitness=float(job.seed % 97))


def config(timeout_s: float = 0.0) -> cfg.RunConfig:
    return cfg.override(cfg.preset("smoke"), [
        "evolution.population=2", "evolution.tournaments_per_generation=1",
        "evolution.generations=1", "evolution.workers=1", f"evolution.job_timeout_s={timeout_s}"])


def executor(c: cfg.RunConfig) -> LocalExecutor:
    return LocalExecutor(1, job_timeout_s=c.evolution.job_timeout_s, target=TARGET)


def test_a_frozen_training_is_named_and_the_run_goes_on_when_it_wakes(tmp_path: Path) -> None:
    run, events = tmp_path / "run", []

    def seen(s: Snapshot) -> None:
        if s.event not in events:
            events.append(s.event)
        if "has reported no progress" in s.event:  # wake it: the run then finishes
            os.kill(int((run / "froze").read_text()), signal.SIGCONT)

    snap = evolve(run, config(), make_executor=executor, on_progress=seen, stall_s=2.0)
    stalls = [e for e in events if "has reported no progress" in e]
    assert len(stalls) == 1, events
    assert stalls[0].startswith("warning: g") and " on cpu:0 " in stalls[0]
    assert "the run waits for it: set evolution.job_timeout_s" in stalls[0]
    assert (snap.done, snap.failed) == (3, 0)


def test_with_a_job_timeout_a_frozen_training_is_retried(tmp_path: Path) -> None:
    run, events = tmp_path / "run", []
    snap = evolve(run, config(timeout_s=4.0), make_executor=executor,
                  on_progress=lambda s: events.append(s.event), stall_s=2.0)
    assert any("it is retried once it runs past evolution.job_timeout_s=4 s" in e
               for e in events)
    assert (snap.done, snap.failed) == (3, 0)
    with Store.open(run, readonly=True) as store:
        frozen = [r for r in store.agents() if r.failed_attempts]
    assert len(frozen) == 1 and frozen[0].attempts == 2  # killed at the timeout, trained again

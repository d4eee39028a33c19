"""The batch loop of `darlei noise` and `darlei evaluate`: per-worker threads, and a full disk
that stops the batch (exit 75 at the CLI) instead of being stored as a failed training.

The trainings go through the real local executor and the real store; the job function is
swapped for `disk_train` below (the executor takes any 'module:function').
"""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

import pytest

from darlei import config as cfg
from darlei.contracts.job import TrainJob
from darlei.contracts.result import TrainResult
from darlei.execution.batch import worker_config
from darlei.execution.executors import LocalExecutor
from darlei.experiments import evaluate as evaluate_mod
from darlei.experiments import noise
from darlei.store import evaluations, retrains
from darlei.store.db import Store
from tests.results import train_result
from tests.test_evaluate import agent, make_run

TARGET = f"{__name__}:disk_train"


def disk_train(job: TrainJob, device: str | None, report: Any) -> TrainResult:
    """Trains nothing; the agent named 'full' finds the disk full when it saves."""
    if job.name == "full":
        raise OSError(errno.ENOSPC, "No space left on device", str(Path(job.out_dir or ".")))
    steps = job.config.train.total_steps
    report(steps, steps, 1000.0)
    return train_result(fitness=(job.seed % 1000) / 1000, env_steps=steps)


def executor(workers: int) -> LocalExecutor:
    return LocalExecutor(workers, target=TARGET)


def test_worker_threads_fill_only_the_automatic_counts() -> None:
    base = cfg.preset("smoke")
    assert (base.train.torch_threads, base.task.nthread) == (0, 0)
    both = worker_config(base, 3)
    assert (both.train.torch_threads, both.task.nthread) == (3, 3)
    mine = worker_config(cfg.override(base, ["train.torch_threads=1"]), 3)
    assert (mine.train.torch_threads, mine.task.nthread) == (1, 3)
    assert worker_config(base, 0) == base


def test_a_full_disk_stops_noise_and_keeps_what_finished(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 3.0), agent(1, 1.0, name="full")])
    with pytest.raises(OSError, match=r"No space left .*\(training full seed \d+\)") as e:
        noise.measure(run, "best:2", 1, make_executor=executor)
    assert e.value.errno == errno.ENOSPC
    with Store.open(run, readonly=True) as store:
        rows = {r.agent_id: r.status for r in retrains.read(store)}
    assert rows == {"a0": "done", "full": "pending"}  # not stored as failed: a rerun trains it


def test_a_full_disk_stops_an_evaluation_and_keeps_what_finished(tmp_path) -> None:
    run = make_run(tmp_path / "run", [agent(0, 3.0), agent(1, 1.0, name="full")])
    with pytest.raises(OSError, match=r"\(training full on flat seed 0\)") as e:
        evaluate_mod.evaluate(run, ["flat"], "best:2", 400, 1, make_executor=executor)
    assert e.value.errno == errno.ENOSPC
    with Store.open(run, readonly=True) as store:
        rows = {r.agent_id: r.status for r in evaluations.read(store)}
    assert rows == {"a0": "done", "full": "pending"}

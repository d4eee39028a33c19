"""Chaos: SIGKILLs of the engine and of its workers, Ctrl-C at start-up and mid-run, a run
directory on a disk that fills up. After each, the run resumes, no agent is lost or
duplicated, lineage and windows stay consistent, and with one worker the run equals the one
left alone (the same agents, parents, genomes and fitness).

Slow: every test trains small creatures for real in `darlei evolve` subprocesses.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from darlei.evolution.engine import Engine, _insert_initial
from darlei.execution.executors import LocalExecutor, Outcome
from darlei.store.db import Store
from tests import disk_support
from tests.kill_support import done_count, tiny_evolve
from tests.test_evolution_engine import check_run, lineage_key, tiny

NEW = tiny_evolve(4)


def resume_cmd(run: Path) -> list[str]:
    return [sys.executable, "-m", "darlei", "evolve", "--resume", "--run-dir", str(run), "--json"]


def workers_of(pid: int) -> list[int]:
    """The engine's live worker processes (spawned children; not multiprocessing's resource
    tracker, its other child)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    out = []
    for child in (int(p) for p in text.split()):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline:
            out.append(child)
    return out


def wait_for(run: Path, proc: subprocess.Popen, done: int, limit: float = 300.0) -> None:
    end = time.time() + limit
    while proc.poll() is None and time.time() < end and done_count(run) < done:
        time.sleep(0.1)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list:
    ref = tmp_path_factory.mktemp("ref") / "run"
    subprocess.run([*NEW, "--run-dir", str(ref)], check=True, capture_output=True,
                   timeout=600)
    return lineage_key(check_run(ref))


def test_killing_the_engine_spends_no_retry(tmp_path: Path) -> None:
    """Trainings lost with a killed engine are re-queued as lost attempts; a later crash of a
    worker still has every retry (before, each engine kill spent one)."""
    config = tiny(1, population=2, gens=0)
    with Store.create(tmp_path, config) as store:
        _insert_initial(store, config)
        a = store.agents()[0].id
        for _ in range(3):  # three engines died while training a
            store.mark_running(a, "cpu:0")
            store.mark_pending(a, lost=True)
        store.mark_running(a, "cpu:0")
        engine = Engine(tmp_path, config, store, LocalExecutor(1))  # never submitted to
        engine._record(Outcome(agent_id=a, worker="cpu:0", ok=False, retry=True,
                               error="worker cpu:0 died (killed by SIGKILL)"))
        r = store.agent(a)
        assert (r.status, r.attempts, r.lost_attempts, r.failed_attempts) == ("pending", 4, 3, 1)
        for _ in range(config.evolution.max_retries):
            store.mark_running(a, "cpu:0")
            engine._record(Outcome(agent_id=a, worker="cpu:0", ok=False, retry=True,
                                   error="worker cpu:0 died (killed by SIGKILL)"))
        r = store.agent(a)
        assert r.status == "failed" and r.failed_attempts == config.evolution.max_retries + 1
        assert "3 failed attempts" in r.failure


@pytest.mark.slow
def test_random_kills_of_engine_and_workers(tmp_path: Path, reference: list) -> None:
    run = tmp_path / "run"
    rng = np.random.default_rng(5)
    # four events at increasing done-counts: two engine kills, two worker kills, shuffled
    targets = sorted(int(t) for t in rng.choice(np.arange(1, len(reference)), 4, replace=False))
    kinds = list(rng.permutation(["engine", "engine", "worker", "worker"]))
    cmd = [*NEW, "--run-dir", str(run)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    killed_workers = 0
    for target, kind in zip(targets, kinds, strict=True):
        wait_for(run, proc, target)
        time.sleep(float(rng.uniform(0.2, 1.5)))  # mid-training, or right after a result
        if kind == "worker":
            workers = workers_of(proc.pid)
            if workers:
                os.kill(workers[0], signal.SIGKILL)
                killed_workers += 1
            continue
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        time.sleep(0.6)  # orphaned workers notice their engine is gone and exit
        proc = subprocess.Popen(resume_cmd(run), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()[-2000:]
    records = check_run(run)
    assert lineage_key(records) == reference  # nothing lost, duplicated or decided otherwise
    assert killed_workers >= 1
    # a SIGKILL-ed worker (the kernel's out-of-memory killer, or a hand) is the machine's
    # fault: its training was retried without spending a retry
    assert sum(r.lost_attempts for r in records) >= killed_workers
    assert all(r.failed_attempts == 0 for r in records)


@pytest.mark.slow
def test_ctrl_c_at_start_up_and_mid_run(tmp_path: Path, reference: list) -> None:
    run = tmp_path / "run"
    for delay, done in ((0.8, 0), (0.3, 2)):  # while workers import; then after 2 agents
        stored = (run / "population.sqlite").exists()
        cmd = resume_cmd(run) if stored else [*NEW, "--run-dir", str(run)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        wait_for(run, proc, done)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        text = err.decode()
        assert proc.returncode == 130, text[-2000:]
        assert "Traceback" not in text and "KeyboardInterrupt" not in text, text[-2000:]
        # with a store, how to finish the run; before one, there is nothing to resume
        assert ("darlei evolve --resume" in text) == (run / "population.sqlite").exists(), text
        time.sleep(0.6)
    proc = subprocess.run(resume_cmd(run), capture_output=True, timeout=600)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert lineage_key(check_run(run)) == reference


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [0.2 * i for i in range(1, 14)])
def test_ctrl_c_before_training_starts(tmp_path: Path, delay_s: float) -> None:
    """Ctrl-C at points across start-up (imports of torch, MuJoCo and the glfw helper process
    that `import mujoco` runs, then the first rollout): one line and exit 130 each time."""
    xml = Path(__file__).resolve().parent.parent / "darlei" / "assets" / "quadruped.xml"
    proc = subprocess.Popen([sys.executable, "-m", "darlei", "train", str(xml), "--preset",
                             "smoke", "--out", str(tmp_path / "t")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    text = err.decode()
    assert proc.returncode == 130 and "Traceback" not in text, text[-2000:]
    assert "interrupted" in text


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MB tmpfs; skipped where this process may not mount one."""
    with disk_support.small_disk(tmp_path, "1m") as mount:
        yield mount


@pytest.mark.slow
def test_a_run_on_a_disk_that_fills_up_resumes_after_space_is_freed(small_disk: Path,
                                                                     reference: list) -> None:
    """Checkpoints (~0.25 MB each) fill the 1 MB disk part-way: one line, exit 75, the store
    consistent; after the disk is made larger, --resume finishes the same run."""
    run = small_disk / "run"
    proc = subprocess.run([*NEW, "--run-dir", str(run)], capture_output=True,
                          timeout=600)
    err = proc.stderr.decode()
    assert proc.returncode == 75, err[-2000:]
    assert "Traceback" not in err and f"darlei evolve --resume --run-dir {run}" in err
    with Store.open(run, readonly=True) as store:
        assert 0 < store.counts()["done"] < len(reference)
        assert store.counts()["failed"] == 0  # a full disk fails no creature
    subprocess.run(["mount", "-o", "remount,size=64m", str(small_disk)], check=True)
    proc = subprocess.run(resume_cmd(run), capture_output=True, timeout=600)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert lineage_key(check_run(run)) == reference

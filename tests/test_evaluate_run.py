"""`darlei evaluate` with real trainings on a tiny evolution run: end to end, SIGKILL, Ctrl-C."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from darlei.cli import main
from darlei.store import evaluations
from darlei.store.db import Store
from tests.kill_support import DARLEI, tiny_evolve

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A finished one-generation run: 3 initial agents and 2 children of 2048 env steps."""
    run = tmp_path_factory.mktemp("evaluate") / "run"
    done = subprocess.run([*tiny_evolve(3, generations=1), "--run-dir", str(run)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return run


def rows(run: Path) -> list[evaluations.Evaluation]:
    with Store.open(run, readonly=True) as store:
        return evaluations.read(store)


def copy_run(run: Path, to: Path) -> Path:
    """A copy of the run's store and config (each test evaluates its own copy)."""
    to.mkdir(parents=True)
    with Store.open(run, readonly=True) as store:
        store._conn.execute(f"VACUUM INTO '{to / 'population.sqlite'}'")
    (to / "config.yaml").write_text((run / "config.yaml").read_text())
    return to


def test_evaluate_trains_stores_resumes_and_reports(tiny_run, tmp_path, capsys) -> None:
    run = copy_run(tiny_run, tmp_path / "run")
    args = ["evaluate", str(run), "--tasks", "flat,variable", "--agents", "best:2",
            "--steps", "1024", "--seeds", "1", "--json"]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    assert [t["task"] for t in first["tasks"]] == ["flat", "variable"]
    assert len(first["agents"]) == 2 and len(first["cells"]) == 4
    stored = rows(run)
    assert len(stored) == 4 and {r.status for r in stored} == {"done"}
    for r in stored:
        assert r.env_steps >= 1024 and r.fitness is not None and r.auc is not None
        x, y = r.curve_points()
        assert len(x) >= 2 and x[-1] == r.env_steps  # one point per PPO update
        out = run / "agents" / r.agent_id / "evaluate" / f"{r.task}-1024" / "seed-0"
        assert (out / "checkpoint.pt").is_file() and (out / "curve.json").is_file()
    assert main(args) == 0  # nothing left to train: the same rows, untouched
    assert json.loads(capsys.readouterr().out) == first
    assert [r.finished_at for r in rows(run)] == [r.finished_at for r in stored]
    assert main(["report", str(run), "--no-thumbnails"]) == 0
    html = (run / "report" / "index.html").read_text()
    assert "variable (1,024 env steps)" in html and "figures/evaluation.png" in html


def _wait_for(run: Path, done: int, proc: subprocess.Popen, limit: float = 240) -> None:
    end = time.time() + limit
    while time.time() < end and proc.poll() is None:
        if (run / "population.sqlite").exists() and sum(
                r.status == "done" for r in rows(run)) >= done:
            return
        time.sleep(0.2)
    raise AssertionError(f"no {done} evaluations done in time (exit {proc.poll()})")


def test_evaluate_resumes_after_sigkill_and_ctrl_c(tiny_run, tmp_path) -> None:
    run = copy_run(tiny_run, tmp_path / "run")
    cmd = [*DARLEI, "evaluate", str(run), "--tasks", "flat,variable", "--agents", "best:2",
           "--steps", "2048", "--seeds", "1", "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _wait_for(run, 1, proc)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    killed = {r.key: r for r in rows(run) if r.status == "done"}
    assert 1 <= len(killed) < 4
    time.sleep(0.6)  # the orphaned worker notices its engine is gone
    # Ctrl-C: one line, exit 130, what was kept stays
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for(run, len(killed) + 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert proc.returncode == 130 and lines[-1].startswith("darlei: interrupted: "), err
    assert "evaluation trainings are stored; run the same `darlei evaluate` again" in lines[-1]
    assert "Traceback" not in err
    # the rerun trains only what is missing; every earlier result is kept as it was
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    final = {r.key: r for r in rows(run)}
    assert len(final) == 4 and {r.status for r in final.values()} == {"done"}
    assert all(final[k].finished_at == r.finished_at for k, r in killed.items())

"""The local executor's process mechanics with small real job functions (no training).

The training job itself runs end to end in tests/test_evolution_engine.py; here the job
function is swapped for the ones below (the executor takes any 'module:function'), so dying,
raising and hanging workers can be tested in a fraction of a second each.
"""

from __future__ import annotations

import errno
import os
import signal
import time
from typing import Any

import pytest

from darlei.errors import RunError, SimulationError
from darlei.execution.executors import Executor, Job, LocalExecutor, Outcome, placements
from tests import fault_jobs

TARGET = f"{__name__}:job"


def job(payload: dict[str, Any], device: str | None, report: Any) -> dict[str, Any]:
    """What each kind of payload asks the worker to do."""
    kind = payload["kind"]
    if kind == "progress":
        for k in range(1, 4):
            report(k * 100, 300, 50.0)
            time.sleep(0.6)
        return {"pid": os.getpid()}
    if kind == "echo":
        return {"pid": os.getpid(), "value": payload["value"], "device": device,
                "omp": os.environ.get("OMP_WAIT_POLICY"),
                "cuda": os.environ.get("CUDA_VISIBLE_DEVICES")}
    if kind == "sleep":
        time.sleep(payload["seconds"])
        return {"pid": os.getpid()}
    if kind == "unstable":
        raise SimulationError("creature blew up in 90% of the worlds")
    if kind == "crash":
        raise ValueError("something broke")
    if kind == "disk_full":
        raise OSError(errno.ENOSPC, "No space left on device", "/x/checkpoint.pt")
    if kind == "report_forever":
        for k in range(1, 10_000):
            report(k, 10_000, 1.0)
            time.sleep(0.2)
        return {}
    if kind == "suicide":
        os.kill(os.getpid(), signal.SIGKILL)
    if kind == "out_of_memory":
        fault_jobs.out_of_memory()
    if kind == "out_of_descriptors":
        fault_jobs.out_of_descriptors()
    if kind == "libgomp_death":
        fault_jobs.libgomp_death()
    raise AssertionError(kind)


def collect(ex: Executor, n: int, limit: float = 60.0) -> list[Outcome]:
    """The outcomes of n submitted jobs (any executor), waiting at most `limit` seconds."""
    out: list[Outcome] = []
    end = time.time() + limit
    while len(out) < n and time.time() < end:
        out += ex.wait(0.5)
    assert len(out) == n, out
    return out


def test_placements_round_robin_over_gpus() -> None:
    assert [p[0] for p in placements(2, (), 1)] == ["cpu:0", "cpu:1"]
    slots = placements(99, (0, 1), 2)
    assert [(name, env["CUDA_VISIBLE_DEVICES"]) for name, _, env in slots] == [
        ("cuda:0/0", "0"), ("cuda:1/0", "1"), ("cuda:0/1", "0"), ("cuda:1/1", "1")]
    assert {device for _, device, _ in slots} == {"cuda:0"}
    with pytest.raises(RunError):
        placements(0, (), 1)


def test_results_errors_and_worker_reuse() -> None:
    with LocalExecutor(2, target=TARGET) as ex:
        assert ex.slots == 2 and ex.free_slots() == 2
        h0 = ex.submit(Job("a", {"kind": "echo", "value": 1}))
        h1 = ex.submit(Job("b", {"kind": "unstable"}))
        assert (h0.worker, h1.worker) == ("cpu:0", "cpu:1")
        with pytest.raises(RunError, match="no free worker"):
            ex.submit(Job("c", {"kind": "echo", "value": 0}))
        outs = {o.agent_id: o for o in collect(ex, 2)}
        assert outs["a"].ok and outs["a"].result["value"] == 1
        assert outs["a"].result["omp"] == "PASSIVE"
        assert not outs["b"].ok and not outs["b"].retry
        assert outs["b"].error == "SimulationError: creature blew up in 90% of the worlds"
        pid = outs["a"].result["pid"]
        ex.submit(Job("c", {"kind": "crash"}))
        ex.submit(Job("d", {"kind": "echo", "value": 2}))
        outs = {o.agent_id: o for o in collect(ex, 2)}
        assert outs["c"].retry and outs["c"].error.startswith("ValueError: something broke")
        # the traceback travels to the engine for the agent's crash log, not to stderr
        assert "Traceback" in outs["c"].detail and "something broke" in outs["c"].detail
        assert outs["d"].result["pid"] in (pid, outs["d"].result["pid"])
        assert ex.free_slots() == 2


def test_worker_killed_mid_job_is_reported_and_replaced() -> None:
    with LocalExecutor(1, target=TARGET) as ex:
        ex.submit(Job("a", {"kind": "echo", "value": 0}))
        pid = collect(ex, 1)[0].result["pid"]
        ex.submit(Job("b", {"kind": "sleep", "seconds": 30}))
        time.sleep(0.3)
        os.kill(pid, signal.SIGKILL)
        (out,) = collect(ex, 1, limit=10)
        assert not out.ok and out.retry and "died (killed by SIGKILL)" in out.error
        ex.submit(Job("c", {"kind": "echo", "value": 3}))
        (out,) = collect(ex, 1)
        assert out.ok and out.result["pid"] != pid  # a fresh worker took the slot


def test_worker_that_kills_itself() -> None:
    with LocalExecutor(1, target=TARGET) as ex:
        ex.submit(Job("a", {"kind": "suicide"}))
        (out,) = collect(ex, 1)
        assert out.retry and "SIGKILL" in out.error
        # the kernel's out-of-memory killer sends SIGKILL: never the body's fault
        assert out.machine_errno == errno.ENOMEM and "out-of-memory killer" in out.error


def test_the_machines_faults_are_told_apart_from_the_bodys() -> None:
    """Real faults under real limits in the worker: MuJoCo cannot allocate (before: a
    ModelError, "MJCF does not compile", stored as the body's failure), descriptors run out,
    libgomp kills the worker when torch cannot start its threads (before: "worker died (exit
    code 1)", retried, then failed)."""
    with LocalExecutor(1, target=TARGET) as ex:
        ex.submit(Job("oom", {"kind": "out_of_memory"}))
        (out,) = collect(ex, 1)
        assert out.machine_errno == errno.ENOMEM, out
        assert out.error.startswith("out of memory") and "Could not allocate memory" in out.error
        ex.submit(Job("fds", {"kind": "out_of_descriptors"}))
        (out,) = collect(ex, 1)
        assert out.machine_errno == errno.EMFILE and "Too many open files" in out.error, out
        ex.submit(Job("body", {"kind": "unstable"}))  # the same worker: limits put back
        (out,) = collect(ex, 1)
        assert not out.machine_errno and not out.retry and "SimulationError" in out.error
        ex.submit(Job("gomp", {"kind": "libgomp_death"}))
        (out,) = collect(ex, 1, limit=120)
        assert "died (exit code 1)" in out.error and "Thread creation failed" in out.error, out
        assert out.machine_errno == errno.EAGAIN and "libgomp" in out.detail


def test_job_timeout_kills_and_reports() -> None:
    with LocalExecutor(1, target=TARGET, job_timeout_s=1.0) as ex:
        ex.submit(Job("a", {"kind": "sleep", "seconds": 60}))
        t = time.time()
        (out,) = collect(ex, 1, limit=15)
        assert out.retry and "job_timeout_s" in out.error
        assert time.time() - t < 10


def test_a_wall_clock_jump_kills_no_training(monkeypatch) -> None:
    """The time limit is measured on the monotonic clock: the wall clock jumping an hour ahead
    (NTP, a suspended laptop, a hand) while a job runs ends nothing (before, the job was killed
    as past its limit and retried, then failed)."""
    real = time.time
    with LocalExecutor(1, target=TARGET, job_timeout_s=30.0) as ex:
        ex.submit(Job("a", {"kind": "sleep", "seconds": 1.5}))
        monkeypatch.setattr(time, "time", lambda: real() + 3600.0)
        (out,) = collect(ex, 1, limit=20)
    assert out.ok, out.error


def test_cancel_and_shutdown_stop_workers() -> None:
    ex = LocalExecutor(1, target=TARGET)
    ex.submit(Job("a", {"kind": "echo", "value": 0}))
    pid = collect(ex, 1)[0].result["pid"]
    ex.submit(Job("b", {"kind": "sleep", "seconds": 60}))
    assert ex.cancel("b") and not ex.cancel("b")
    assert ex.free_slots() == 1
    assert ex.wait(0.1) == []
    ex.shutdown()
    time.sleep(0.2)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_progress_reports_reach_the_engine_side() -> None:
    with LocalExecutor(1, target=TARGET) as ex:
        ex.submit(Job("a", {"kind": "progress"}))
        seen = []
        end = time.time() + 20
        outs: list[Outcome] = []
        while not outs and time.time() < end:
            outs = ex.wait(0.5)
            if "a" in ex.progress():
                seen.append(ex.progress()["a"].env_steps)
        assert outs and outs[0].ok
        assert seen and seen == sorted(seen) and seen[-1] <= 300 and min(seen) >= 100
        assert ex.progress() == {}  # a finished job has no progress left


def test_a_full_disk_is_the_machines_fault_not_the_attempts() -> None:
    with LocalExecutor(1, target=TARGET) as ex:
        ex.submit(Job("a", {"kind": "disk_full"}))
        (out,) = collect(ex, 1)
        assert not out.ok and out.machine_errno == errno.ENOSPC
        assert "writing /x/checkpoint.pt" in out.error


ORPHAN = """
import multiprocessing as mp, os, sys, time
from darlei.execution.worker import worker_main
if __name__ == "__main__":
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=True)
    proc = ctx.Process(target=worker_main, args=(child, {}, sys.argv[1], os.getpid()))
    proc.start()
    child.close()
    parent.send(({"kind": "report_forever"}, None))
    parent.recv()  # the job runs and reports
    parent.close()  # the engine's end is gone, as when it is killed
    proc.join(30)
    print(proc.exitcode)
"""


def test_a_worker_whose_engine_is_gone_exits_without_a_traceback(tmp_path) -> None:
    import subprocess
    import sys

    script = tmp_path / "orphan.py"
    script.write_text(ORPHAN)
    done = subprocess.run([sys.executable, str(script), "tests.test_evolution_executor:job"],
                          capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": os.getcwd()}, check=False)
    assert done.stdout.strip() == "3", done.stderr  # ORPHANED, at its next report
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr

"""The Ray executor's mechanics on a real local Ray instance, with small job functions.

One Ray instance serves the module (starting one takes seconds); the job functions below stand
in for training (the executor takes any 'module:function'), so results, errors, files, progress,
killed workers and timeouts are each tested in a second or two. Training through Ray runs in
tests/test_ray_evolution.py, nodes that come and go in tests/test_ray_cluster.py.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ray = pytest.importorskip("ray", reason="the Ray executor needs the ray extra")

from darlei.errors import RunError, SimulationError  # noqa: E402
from darlei.execution.executors import Job, Outcome  # noqa: E402
from darlei.execution.ray_executor import RayExecutor, connect  # noqa: E402
from tests.ray_support import worker_env  # noqa: E402
from tests.test_evolution_executor import collect  # noqa: E402

TARGET = f"{__name__}:job"


@dataclasses.dataclass(frozen=True)
class FileJob:
    """A job that writes files, like a TrainJob with an out_dir."""

    name: str
    out_dir: str | None = None


def job(payload: Any, device: str | None, report: Any) -> dict[str, Any]:
    """What each payload asks the Ray worker to do."""
    if isinstance(payload, FileJob):
        out = Path(payload.out_dir)  # the node's folder: the head's was taken out
        (out / "tb").mkdir(parents=True)
        (out / "result.json").write_text('{"ok": 1}')
        (out / "tb" / "events.1").write_bytes(b"\x00\x01")
        return {"out_dir": str(out), "cwd": os.getcwd(), "pid": os.getpid()}
    kind = payload["kind"]
    if kind == "echo":
        return {"pid": os.getpid(), "value": payload["value"], "device": device,
                "omp": os.environ.get("OMP_WAIT_POLICY")}
    if kind == "progress":
        for k in range(1, 6):  # 5 s in all: the board's answers lag when the cores are busy
            report(k * 100, 500, 50.0)
            time.sleep(1.0)
        return {"pid": os.getpid()}
    if kind == "sleep":
        Path(payload["pid_file"]).write_text(str(os.getpid()))
        time.sleep(payload["seconds"])
        return {"pid": os.getpid()}
    if kind == "freeze":  # a worker stopped by SIGSTOP: it never answers again
        Path(payload["pid_file"]).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGSTOP)
        return {"pid": os.getpid()}
    if kind == "unstable":
        raise SimulationError("creature blew up in 90% of the worlds")
    if kind == "crash":
        raise ValueError("something broke")
    raise AssertionError(kind)


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    with worker_env():
        owned = connect(None)  # the path `darlei evolve --executor ray` takes without an address
        yield
        if owned:
            owned.close()


def wait_for_file(path: Path, limit: float = 30.0) -> int:
    end = time.time() + limit
    while not path.exists() or not path.read_text():
        assert time.time() < end, f"{path} never written"
        time.sleep(0.05)
    return int(path.read_text())


def test_results_errors_and_slots(local_ray: None) -> None:
    with RayExecutor(workers=2, target=TARGET) as ex:
        assert ex.slots == 2 and ex.free_slots() == 2 and ex.threads_per_worker == 1
        (name,) = ex.nodes()
        assert name.startswith("ray:") and "/" in name
        h0 = ex.submit(Job("a", {"kind": "echo", "value": 1}))
        h1 = ex.submit(Job("b", {"kind": "unstable"}))
        assert h0.worker == h1.worker == name and ex.free_slots() == 0
        with pytest.raises(RunError, match="no free worker"):
            ex.submit(Job("c", {"kind": "echo", "value": 0}))
        outs = {o.agent_id: o for o in collect(ex, 2)}
        assert outs["a"].ok and outs["a"].result["value"] == 1
        assert outs["a"].result["omp"] == "PASSIVE" and outs["a"].result["pid"] != os.getpid()
        assert outs["a"].worker == name and outs["a"].artifacts == {}
        assert not outs["b"].ok and not outs["b"].retry  # the creature's fault: final
        assert outs["b"].error == "SimulationError: creature blew up in 90% of the worlds"
        ex.submit(Job("c", {"kind": "crash"}))
        (out,) = collect(ex, 1)
        assert out.retry and out.error.startswith("ValueError: something broke")
        assert ex.free_slots() == 2 and sorted(t.agent_id for t in ex.timings) == ["a", "b", "c"]
        t = ex.timings[0]
        assert t.submitted_at <= t.started_at <= t.finished_at <= t.seen_at
    assert ray.is_initialized()  # an executor leaves a Ray it did not start running
    with RayExecutor(workers=99, target=TARGET) as ex:  # the instance holds fewer: its CPUs
        assert ex.slots == int(ray.cluster_resources()["CPU"])
        assert ex.threads_per_worker == 1
    with RayExecutor(workers=1, target=TARGET) as ex:  # one worker gets the machine's CPUs
        assert ex.slots == 1 and ex.threads_per_worker == int(ray.cluster_resources()["CPU"])


def test_files_come_back_as_bytes_and_the_head_folder_stays_untouched(
        local_ray: None, tmp_path: Path) -> None:
    head_dir = tmp_path / "run" / "agents" / "g1"
    with RayExecutor(workers=1, target=TARGET) as ex:
        ex.submit(Job("g1", FileJob("g1", out_dir=str(head_dir))))
        (out,) = collect(ex, 1)
    assert out.ok, out.error
    assert out.artifacts == {"result.json": b'{"ok": 1}', "tb/events.1": b"\x00\x01"}
    node_dir = out.result["out_dir"]
    assert str(tmp_path) not in node_dir and not Path(node_dir).exists()  # removed on the node
    assert not (tmp_path / "run").exists()  # nothing of the head's folder was made


def test_progress_reaches_the_head(local_ray: None) -> None:
    with RayExecutor(workers=1, target=TARGET) as ex:
        ex.submit(Job("a", {"kind": "progress"}))
        seen: list[int] = []
        outs: list[Outcome] = []
        end = time.time() + 60  # a Ray worker starts slowly on a loaded machine
        while not outs and time.time() < end:
            outs = ex.wait(0.3)
            now = ex.progress()  # once: the job may end between two reads
            if "a" in now:
                seen.append(now["a"].env_steps)
        assert outs and outs[0].ok
        assert seen and seen == sorted(seen) and seen[0] >= 100 and seen[-1] <= 500
        assert ex.progress() == {}


def test_a_killed_ray_worker_is_a_retry_not_a_hang(local_ray: None, tmp_path: Path) -> None:
    with RayExecutor(workers=1, target=TARGET) as ex:
        pid_file = tmp_path / "pid"
        ex.submit(Job("a", {"kind": "sleep", "seconds": 60, "pid_file": str(pid_file)}))
        pid = wait_for_file(pid_file)
        t = time.time()
        os.kill(pid, signal.SIGKILL)
        (out,) = collect(ex, 1, limit=30)
        assert not out.ok and out.retry and "worker process" in out.error and "died" in out.error
        assert time.time() - t < 20
        ex.submit(Job("b", {"kind": "echo", "value": 2}))
        (out,) = collect(ex, 1)
        assert out.ok and out.result["pid"] != pid


def test_timeout_and_cancel_kill_the_task(local_ray: None, tmp_path: Path) -> None:
    with RayExecutor(workers=1, target=TARGET, job_timeout_s=1.5) as ex:
        ex.submit(Job("a", {"kind": "sleep", "seconds": 60, "pid_file": str(tmp_path / "a")}))
        pid = wait_for_file(tmp_path / "a")
        (out,) = collect(ex, 1, limit=20)
        assert out.retry and "job_timeout_s=1.5" in out.error
        ex.submit(Job("b", {"kind": "sleep", "seconds": 60, "pid_file": str(tmp_path / "b")}))
        pid_b = wait_for_file(tmp_path / "b")
        assert ex.cancel("b") and not ex.cancel("b") and ex.free_slots() == 1
        assert ex.wait(0.2) == []
    end = time.time() + 15
    while time.time() < end and any(alive(p) for p in (pid, pid_b)):
        time.sleep(0.2)
    assert not alive(pid) and not alive(pid_b)  # ray.cancel(force=True) ended both workers


@pytest.mark.slow
def test_a_frozen_worker_is_killed_at_the_timeout_and_its_slot_freed(local_ray: None,
                                                                     tmp_path: Path) -> None:
    with RayExecutor(workers=1, target=TARGET, job_timeout_s=2.0) as ex:
        ex.submit(Job("a", {"kind": "freeze", "pid_file": str(tmp_path / "a")}))
        pid = wait_for_file(tmp_path / "a")
        (out,) = collect(ex, 1, limit=20)
        assert out.retry and "job_timeout_s=2 s" in out.error  # the engine retries it
        assert ex.free_slots() == 1  # its slot is free for the retry
    end = time.time() + 15
    while time.time() < end and alive(pid):
        time.sleep(0.2)
    assert not alive(pid)  # the stopped worker was killed, not left frozen


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead too
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


KILLED_ENGINE = """
import sys, time
from darlei.execution.ray_executor import connect
from darlei.execution.ray_reaper import MARK
import os
connect(None)
print(os.environ[MARK], flush=True)
time.sleep(600)
"""


def _instance(mark: str) -> dict[int, str]:
    """pid -> command line of the processes of the local Ray instance tagged `mark`: those that
    carry the tag and those that name its raylet as theirs (the dashboard and runtime-env
    agents)."""
    procs = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            env = set(Path(f"/proc/{pid}/environ").read_bytes().split(b"\0"))
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        procs[int(pid)] = (env, cmd.decode(errors="replace"))
    tag = f"DARLEI_RAY_OWNER={mark}".encode()
    raylets = {p for p, (env, cmd) in procs.items() if tag in env and "raylet" in cmd}
    tags = {tag} | {b"RAY_RAYLET_PID=%d" % p for p in raylets}
    return {p: cmd for p, (env, cmd) in procs.items() if tags & env}


@pytest.mark.slow
def test_a_killed_engine_leaves_no_ray_process_behind() -> None:
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", KILLED_ENGINE], stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": os.getcwd()})
    try:
        mark = proc.stdout.readline().strip()  # type: ignore[union-attr]
        assert mark, "the engine did not start Ray"
        end = time.time() + 60
        while not any("raylet" in c for c in _instance(mark).values()):
            assert time.time() < end, "no raylet started"
            time.sleep(0.5)
        # The agents (which outlived a killed engine) start after the raylet, and how soon
        # depends on the machine's load: take the instance once its processes stop changing.
        ours, stable = _instance(mark), 0
        while stable < 10 and time.time() < end + 60:
            time.sleep(0.5)
            now = _instance(mark)
            stable = stable + 1 if now.keys() == ours.keys() else 0
            ours = now
        assert ours  # GCS, raylet, agents, workers
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    end = time.time() + 30
    while (left := [c for p, c in ours.items() if Path(f"/proc/{p}").exists()]) \
            and time.time() < end:
        time.sleep(0.5)
    assert left == []


RAYLET_DIES = """
import sys, time
from darlei.errors import RunError
from darlei.execution.executors import Job
from darlei.execution.ray_executor import RayExecutor
import ray
with RayExecutor(workers=1, target="tests.test_ray_executor:job") as ex:
    raylet = ray._private.worker._global_node.all_processes["raylet"][0].process.pid
    ex.submit(Job("a", {"kind": "sleep", "seconds": 120, "pid_file": sys.argv[1]}))
    print(raylet, flush=True)
    end = time.time() + 90
    try:
        while time.time() < end:
            ex.wait(1.0)
            ex.free_slots()
    except RunError as e:
        print("RunError:", e, flush=True)
"""


@pytest.mark.slow
def test_a_local_instance_whose_raylet_died_ends_the_run_in_one_line(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", RAYLET_DIES, str(tmp_path / "pid")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": os.getcwd()})
    try:
        raylet = int(proc.stdout.readline())  # type: ignore[union-attr, arg-type]
        wait_for_file(tmp_path / "pid", limit=60)  # the training runs
        os.kill(raylet, signal.SIGKILL)
        out, err = proc.communicate(timeout=100)
    finally:
        proc.kill()
    lines = [line for line in out.splitlines() if line.startswith("RunError:")]
    assert len(lines) == 1, (out, err)
    assert lines[0].startswith("RunError: the Ray raylet of this machine died (")
    assert "resume it with `darlei evolve --resume --executor ray`" in lines[0]
    assert proc.returncode == 0  # and the executor's shutdown did not hang

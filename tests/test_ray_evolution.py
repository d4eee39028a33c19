"""Evolutions through Ray on a real local Ray instance, against the local executor (slow).

The trainings run `spy_train`: the real training job, inside a Ray worker whose Python audit
hook logs every file system change the process makes (opens for writing, renames, removals,
new folders). So the tests see what a Ray worker wrote and what job it received, and can check
that no path of the run directory went out and that nothing under it was written there: the
engine alone writes the run directory.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="the Ray executor needs the ray extra")

from darlei import config as cfg  # noqa: E402
from darlei.evolution.engine import evolve  # noqa: E402
from darlei.execution.ray_executor import connect, ray_executor  # noqa: E402
from darlei.execution.worker import train_job  # noqa: E402
from darlei.store.db import Store  # noqa: E402
from tests.kill_support import kill_after, resume_command  # noqa: E402
from tests.ray_support import worker_env  # noqa: E402
from tests.test_evolution_engine import check_run, lineage_key, tiny  # noqa: E402

pytestmark = pytest.mark.slow

SPY = f"{__name__}:spy_train"
SPY_ENV = "DARLEI_TEST_RAY_SPY"
"""Folder where the spied Ray workers log (inherited by the Ray instance of this module)."""

WRITE_EVENTS = {"os.rename", "os.remove", "os.rmdir", "os.mkdir", "os.truncate", "os.link",
                "os.symlink", "os.chmod", "os.utime", "shutil.rmtree", "shutil.copyfile",
                "shutil.move"}
_hooked: list[list[str]] = []


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if not _hooked:
        return
    if event == "open":
        path, mode, flags = args
        writes = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
            isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT))
        if writes and isinstance(path, (str, bytes, os.PathLike)):
            _hooked[0].append(os.fsdecode(path))
    elif event in WRITE_EVENTS:
        _hooked[0].extend(os.fsdecode(a) for a in args if isinstance(a, (str, bytes, os.PathLike)))


def spy_train(work: Any, device: str | None, report: Any) -> Any:
    """The real training job, logging the job received and every path this process wrote."""
    log = Path(os.environ[SPY_ENV])
    (log / "training.now").write_text(f"{os.getpid()} {work.name}")  # before the hook
    if not _hooked:
        sys.addaudithook(_audit)
        _hooked.append([])
    _hooked[0].clear()
    try:
        return train_job(work, device, report)
    finally:
        written, _hooked[0][:] = list(_hooked[0]), []
        name = f"{os.getpid()}-{uuid.uuid4().hex}"
        saved, _hooked[:] = list(_hooked), []  # the log's own files are not the job's
        (log / f"{name}.json").write_text(json.dumps({"pid": os.getpid(), "written": written}))
        (log / f"{name}.job").write_bytes(pickle.dumps(work))
        _hooked[:] = saved


@pytest.fixture(scope="module")
def spy_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    folder = tmp_path_factory.mktemp("ray-spy")
    with worker_env(**{SPY_ENV: str(folder)}):  # before Ray starts: its workers inherit it
        owned = connect(None)
        yield folder
        if owned:
            owned.close()


def spied(folder: Path) -> tuple[list[dict[str, Any]], list[bytes]]:
    logs = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
    jobs = [p.read_bytes() for p in sorted(folder.glob("*.job"))]
    return logs, jobs


def clear(folder: Path) -> None:
    for p in folder.iterdir():
        p.unlink()


def through_ray(config: cfg.RunConfig) -> Any:
    return ray_executor(config, target=SPY)


def assert_engine_wrote_the_run_dir(run: Path, folder: Path, trainings: int) -> None:
    logs, jobs = spied(folder)
    assert len(logs) == len(jobs) >= trainings
    root = str(run.resolve())
    for blob in jobs:  # the job as the worker received it
        assert root.encode() not in blob and str(run).encode() not in blob
    written = [p for entry in logs for p in entry["written"]]
    assert not [p for p in written if os.path.realpath(p).startswith(root)]
    # the hook did see the trainings write: their checkpoints, in the node's own folder
    assert sum(p.endswith("checkpoint.pt") for p in written) >= trainings
    assert all(entry["pid"] != os.getpid() for entry in logs)


def test_same_run_through_ray_and_local_with_one_worker(spy_dir: Path, tmp_path: Path) -> None:
    config = tiny(5, population=3, per_gen=2, gens=1, workers=1)
    local = check_run(evolve_dir(tmp_path / "local", config))
    clear(spy_dir)
    remote = check_run(evolve_dir(tmp_path / "ray", config, through_ray))
    assert lineage_key(remote) == lineage_key(local)  # same agents, parents and fitness
    assert {r.worker for r in remote} == {n for n in _node_names()}
    assert_engine_wrote_the_run_dir(tmp_path / "ray", spy_dir, len(remote))
    for r in remote:  # every artifact a local worker writes, written here by the engine
        files = {p.relative_to(tmp_path / "ray" / "agents" / r.id).as_posix()
                 for p in (tmp_path / "ray" / "agents" / r.id).rglob("*") if p.is_file()}
        local_files = {p.relative_to(tmp_path / "local" / "agents" / r.id).as_posix()
                       for p in (tmp_path / "local" / "agents" / r.id).rglob("*") if p.is_file()}
        assert {f.split("/")[0] for f in files} == {f.split("/")[0] for f in local_files}
        assert {"genome.json", "model.xml", "checkpoint.pt", "curve.json",
                "result.json", "tb"} <= {f.split("/")[0] for f in files}


def test_a_brain_run_through_ray_equals_the_local_one(spy_dir: Path, tmp_path: Path) -> None:
    """evolution.brain=shared through Ray, one worker: the brain's versions travel out as
    bytes in the jobs (probes included), the trained checkpoints come back as bytes, and the
    run and its brain are byte for byte the local run's."""
    from tests.test_brain import BRAIN, file_hashes, probes_of

    config = tiny(4, *BRAIN, population=3, per_gen=2, gens=1, workers=1)
    local = check_run(evolve_dir(tmp_path / "local", config))
    clear(spy_dir)
    remote = check_run(evolve_dir(tmp_path / "ray", config, through_ray))
    assert lineage_key(remote) == lineage_key(local)
    assert file_hashes(tmp_path / "ray") == file_hashes(tmp_path / "local")
    assert [p.fitness for p in probes_of(tmp_path / "ray")] == \
        [p.fitness for p in probes_of(tmp_path / "local")]
    assert_engine_wrote_the_run_dir(tmp_path / "ray", spy_dir, len(remote))


def test_invariants_when_the_cluster_holds_fewer_than_workers(spy_dir: Path,
                                                              tmp_path: Path) -> None:
    clear(spy_dir)
    run = tmp_path / "run"
    config = tiny(7, "evolution.inherit=parent", population=3, per_gen=2, gens=2, workers=8)
    records = check_run(evolve_dir(run, config, through_ray))
    assert len(records) == 7 and max(r.generation for r in records) == 2
    # a child's warm start went out as the parent checkpoint's bytes, never as a path
    assert all(r.measured("inherited_from") == r.parent_id for r in records if r.parent_id)
    with Store.open(run, readonly=True) as store:
        assert store.live().get("slots") == str(int(ray.cluster_resources()["CPU"]))
    assert_engine_wrote_the_run_dir(run, spy_dir, len(records))


def test_ray_worker_killed_mid_training_is_retried(spy_dir: Path, tmp_path: Path) -> None:
    clear(spy_dir)
    run = tmp_path / "run"
    config = tiny(4, "train.total_steps=32768", population=2, gens=0, workers=1)
    held: dict[str, Any] = {}

    def make(c: cfg.RunConfig) -> Any:
        held["ex"] = ray_executor(c, target=SPY)
        return held["ex"]

    thread = threading.Thread(target=lambda: evolve(run, config, make_executor=make))
    thread.start()
    victim = None
    end = time.time() + 120
    while victim is None and time.time() < end and thread.is_alive():
        now = _training_now(spy_dir)
        if now is not None:
            time.sleep(1.5)  # into training: the Ray worker has its imports from before
            if _training_now(spy_dir) == now and now[1] in held["ex"].progress():
                victim = now[1]
                os.kill(now[0], signal.SIGKILL)
        time.sleep(0.1)
    thread.join(300)
    assert victim is not None and not thread.is_alive()
    records = check_run(run)
    killed = next(r for r in records if r.id == victim)
    assert killed.status == "done" and killed.attempts == 2


def test_engine_killed_and_resumed_through_ray(spy_dir: Path, tmp_path: Path) -> None:
    extra = ["--set", "task.num_envs=32", "--set", "task.episode_length=100", "--set",
             "train.total_steps=2048", "--set", "train.fitness_window=1024", "--set",
             "ppo.minibatch_size=512", "--set", "evolution.population=3", "--set",
             "evolution.tournaments_per_generation=2", "--set", "evolution.generations=2"]
    base = [sys.executable, "-m", "darlei", "evolve", "--preset", "smoke", "--seed", "9",
            "--workers", "1", "--json", "--executor", "ray"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    ref = tmp_path / "ref"  # no address: the command starts (and stops) its own Ray
    done = subprocess.run([*base, "--run-dir", str(ref), *extra], capture_output=True,
                          timeout=600, env=env, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout)["counts"]["done"] == 7  # stdout is the summary alone
    assert "ray" not in done.stderr.lower(), done.stderr[-2000:]  # no Ray start-up chatter
    expected = lineage_key(check_run(ref))
    address = ray.get_runtime_context().gcs_address  # this module's instance: it survives
    run = tmp_path / "run"                           # the engines killed below, as a cluster
    cmd = [*base, "--ray-address", address, "--run-dir", str(run), *extra]
    rng = np.random.default_rng(3)
    seen = []
    for target in [2, 5]:
        seen.append(kill_after(cmd, run, target, delay=float(rng.uniform(0.0, 1.0)), env=env))
        cmd = resume_command(run, "--executor", "ray", "--ray-address", address)
    proc = subprocess.run(cmd, capture_output=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert sum(0 < c["done"] < len(expected) for c in seen) >= 1, seen
    assert lineage_key(check_run(run)) == expected  # nothing lost, duplicated or decided anew


def evolve_dir(run: Path, config: cfg.RunConfig, make: Any = None) -> Path:
    if make is None:
        evolve(run, config)
    else:
        evolve(run, config, make_executor=make)
    return run


def _node_names() -> set[str]:
    from darlei.execution.ray_nodes import alive_nodes

    return {n.name for n in alive_nodes(ray.nodes())}


def _training_now(folder: Path) -> tuple[int, str] | None:
    """(pid, agent id) of the Ray worker that started a training last."""
    try:
        pid, agent = (folder / "training.now").read_text().split()
    except (OSError, ValueError):
        return None
    return int(pid), agent


def _running(run: Path) -> list[tuple[str, str]]:
    try:
        with Store.open(run, readonly=True) as store:
            return [(r.id, r.worker) for r in store.agents("running")]
    except Exception:
        return []

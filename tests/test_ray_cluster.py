"""Nodes that come and go: a simulated Ray cluster (`ray.cluster_utils.Cluster`) on this machine.

Each node is a real raylet with its own worker processes; removing one kills them, as a machine
that dies would. A node started with another `mujoco` first on its PYTHONPATH is a node whose
environment differs from the head's, which the version probe must refuse.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ray = pytest.importorskip("ray", reason="the Ray executor needs the ray extra")

from ray.cluster_utils import Cluster  # noqa: E402

from darlei.errors import RunError  # noqa: E402
from darlei.execution.executors import Job  # noqa: E402
from darlei.execution.ray_executor import RayExecutor, connect, ray_executor  # noqa: E402
from darlei.store.db import Store  # noqa: E402
from tests.ray_support import worker_env  # noqa: E402
from tests.test_evolution_engine import check_run, tiny  # noqa: E402
from tests.test_evolution_executor import collect  # noqa: E402

TARGET = f"{__name__}:job"


def job(payload: dict[str, Any], device: str | None, report: Any) -> dict[str, Any]:
    time.sleep(payload.get("seconds", 0.0))
    return {"node": ray.get_runtime_context().get_node_id()}


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    """A head that runs no training (0 CPUs) and two nodes of one CPU each."""
    with worker_env():  # nodes added later by the tests inherit it too
        c = Cluster(initialize_head=True,
                    head_node_args={"num_cpus": 0, "include_dashboard": False})
        for _ in range(2):
            c.add_node(num_cpus=1)
        connect(c.address)
        yield c
        ray.shutdown()
        c.shutdown()


def until(check: Any, limit: float = 30.0) -> None:
    end = time.time() + limit
    while not check():
        assert time.time() < end, "timed out"
        time.sleep(0.2)


def node_of(c: Cluster, worker: str) -> Any:
    """The cluster's node whose id the worker name 'ray:<ip>/<id6>' ends with."""
    return next(n for n in c.list_all_nodes() if n.node_id.startswith(worker.split("/")[-1]))


def test_a_node_that_dies_loses_only_its_training(cluster: Cluster) -> None:
    with RayExecutor(workers=4, target=TARGET) as ex:
        assert ex.slots == 2 and len(ex.nodes()) == 2  # the head holds none
        a = ex.submit(Job("a", {"seconds": 60}))
        b = ex.submit(Job("b", {"seconds": 1.5}))
        assert a.worker != b.worker  # spread over the nodes
        time.sleep(1.0)
        cluster.remove_node(node_of(cluster, a.worker))
        outs = {o.agent_id: o for o in collect(ex, 2, limit=30)}
        assert outs["a"].retry and not outs["a"].ok and "died" in outs["a"].error
        assert outs["b"].ok  # the other node's training finished undisturbed
        assert ex.slots == 1 and a.worker not in ex.nodes()
        retry = ex.submit(Job("a", {"seconds": 0}))  # what the engine does with retry=True
        assert retry.worker == b.worker
        (out,) = collect(ex, 1)
        assert out.ok
        cluster.add_node(num_cpus=1)  # a node joins: probed, then it takes trainings
        until(lambda: ex.slots == 2)
        assert len(ex.nodes()) == 2


@pytest.mark.slow
def test_a_cluster_whose_nodes_all_left_is_named(cluster: Cluster) -> None:
    with RayExecutor(workers=4, target=TARGET) as ex:
        assert ex.slots == 2 and ex.waiting_for() is None
        try:
            for node in list(cluster.worker_nodes):
                cluster.remove_node(node)
            until(lambda: ex.slots == 0)
            why = ex.waiting_for()
            assert why is not None and why.startswith(
                "no node of the Ray cluster can hold a training (1 CPUs): ray:")
            assert "(0 CPUs)" in why  # the head is alive and holds none
        finally:
            for _ in range(2):  # give the module its two nodes back
                cluster.add_node(num_cpus=1)
        until(lambda: ex.slots == 2)
        assert ex.waiting_for() is None


def test_a_node_with_another_mujoco_is_refused(cluster: Cluster, tmp_path: Path,
                                              caplog: pytest.LogCaptureFixture) -> None:
    fake = tmp_path / "site" / "mujoco"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text('__version__ = "3.2.7"\n')
    with RayExecutor(workers=4, target=TARGET) as running, caplog.at_level(logging.WARNING):
        before = running.slots
        bad = cluster.add_node(num_cpus=1, env_vars={"PYTHONPATH": str(fake.parent)})
        try:
            # a node that joins a running run (seen when the engine next asks for slots)
            until(lambda: running.slots >= 0 and "MuJoCo 3.2.7" in caplog.text)
            assert running.slots == before  # ... is left out, and the run goes on
            assert bad.node_id[:6] not in " ".join(running.nodes())
            with pytest.raises(RunError) as err:  # a node there at the start stops the start
                RayExecutor(workers=4, target=TARGET)
            line = str(err.value)
            assert "\n" not in line and bad.node_id[:6] in line
            assert "runs darlei 0.1.0 with MuJoCo 3.2.7" in line
            assert f"the head darlei 0.1.0 with MuJoCo {ray_mujoco()}" in line
        finally:
            cluster.remove_node(bad)


def ray_mujoco() -> str:
    import mujoco

    return mujoco.__version__


@pytest.mark.slow
def test_node_removed_mid_training_evolution_finishes(cluster: Cluster, tmp_path: Path) -> None:
    run = tmp_path / "run"
    config = tiny(4, "train.total_steps=24576", population=2, per_gen=1, gens=1, workers=2)
    box: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: box.setdefault("snap", _evolve(run, config)))
    thread.start()
    victim: tuple[str, str] | None = None
    end = time.time() + 120
    while victim is None and time.time() < end and thread.is_alive():
        running = _running(run)
        if running:
            time.sleep(2.0)  # well into the training (imports done, task built)
            running = _running(run)
            if running:
                victim = running[0]
                cluster.remove_node(node_of(cluster, victim[1]))
        time.sleep(0.2)
    thread.join(300)
    assert victim is not None and not thread.is_alive()
    records = check_run(run)
    killed = next(r for r in records if r.id == victim[0])
    assert killed.status == "done" and killed.attempts == 2
    assert killed.worker != victim[1]  # retried on the node that was left
    cluster.add_node(num_cpus=1)  # give the module its two nodes back


def _evolve(run: Path, config: Any) -> Any:
    from darlei.evolution.engine import evolve

    return evolve(run, config, make_executor=ray_executor)


def _running(run: Path) -> list[tuple[str, str]]:
    if not (run / "population.sqlite").exists():
        return []
    try:
        with Store.open(run, readonly=True) as store:
            return [(r.id, r.worker) for r in store.agents("running") if r.worker]
    except Exception:  # created but not yet initialized
        return []

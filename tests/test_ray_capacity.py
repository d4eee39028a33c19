"""The slot arithmetic of the Ray executor and its version check, without a cluster."""

from __future__ import annotations

import pickle

from darlei.contracts.job import make_job
from darlei.execution.ray_nodes import (
    Demand,
    NodeView,
    alive_nodes,
    capacity,
    describe,
    plan,
    total_slots,
)
from darlei.execution.ray_probe import mismatch, versions
from darlei.execution.ray_remote import to_wire
from tests.test_evolution_engine import tiny


def node(i: int, cpus: float, gpus: float = 0.0) -> NodeView:
    return NodeView(f"{i:02d}" + "ab" * 27, f"10.0.0.{i}", cpus, gpus)


def test_alive_nodes_from_ray_nodes() -> None:
    raw = [{"NodeID": "ff" * 28, "Alive": True, "NodeManagerAddress": "10.0.0.9",
            "Resources": {"CPU": 8.0, "GPU": 2.0}},
           {"NodeID": "00" * 28, "Alive": False, "Resources": {"CPU": 64.0}},
           {"NodeID": "11" * 28, "Alive": True, "NodeManagerAddress": "10.0.0.1",
            "Resources": {"memory": 1e9}}]
    views = alive_nodes(raw)
    assert [(v.ip, v.cpus, v.gpus) for v in views] == [("10.0.0.1", 0.0, 0.0),
                                                       ("10.0.0.9", 8.0, 2.0)]
    assert views[1].name == "ray:10.0.0.9/ffffff"
    assert describe(views) == ("ray:10.0.0.1/111111 (0 CPUs), "
                               "ray:10.0.0.9/ffffff (8 CPUs, 2 GPUs)")


def test_cpu_plan_shares_the_cluster_like_the_local_executor() -> None:
    one = [node(1, 2)]  # this machine: the local executor gives 2 // W threads
    assert plan(one, workers=1, torch_threads=0, use_gpus=True, workers_per_gpu=1) == Demand(2)
    assert plan(one, workers=2, torch_threads=0, use_gpus=True, workers_per_gpu=1) == Demand(1)
    assert plan(one, workers=8, torch_threads=0, use_gpus=True, workers_per_gpu=1) == Demand(1)
    assert total_slots(one, Demand(1), 8) == 2  # the cap is more than the machine holds
    cluster = [node(1, 32), node(2, 32), node(3, 0)]
    d = plan(cluster, workers=16, torch_threads=0, use_gpus=False, workers_per_gpu=1)
    assert d == Demand(4) and total_slots(cluster, d, 16) == 16
    d = plan(cluster, workers=100, torch_threads=0, use_gpus=False, workers_per_gpu=1)
    assert d == Demand(1) and total_slots(cluster, d, 100) == 64  # what the cluster holds
    # never more threads than the biggest node has, or no node could run a training
    assert plan([node(1, 4)] * 3, workers=1, torch_threads=0, use_gpus=False,
                workers_per_gpu=1) == Demand(4)
    assert plan(cluster, workers=3, torch_threads=6, use_gpus=False,
                workers_per_gpu=1) == Demand(6)


def test_slots_grow_and_shrink_with_nodes() -> None:
    d = Demand(2)
    nodes = [node(1, 4), node(2, 5)]
    assert [capacity(n, d) for n in nodes] == [2, 2]
    assert total_slots(nodes, d, 99) == 4
    assert total_slots([*nodes, node(3, 8)], d, 99) == 8
    assert total_slots([*nodes, node(3, 8)], d, 6) == 6
    assert total_slots(nodes[:1], d, 6) == 2
    assert total_slots([], d, 6) == 0


def test_gpu_plan_gives_each_training_a_share_of_one_gpu() -> None:
    nodes = [node(1, 16, 2), node(2, 8, 1), node(3, 64)]  # a CPU node takes no GPU training
    d = plan(nodes, workers=15, torch_threads=0, use_gpus=True, workers_per_gpu=5)
    assert d.gpus == 0.2 and d.cpus == 1  # node 2: 8 CPUs for its 5 trainings
    assert [capacity(n, d) for n in nodes] == [10, 5, 0]
    d3 = plan(nodes, workers=15, torch_threads=0, use_gpus=True, workers_per_gpu=3)
    assert [capacity(n, d3) for n in nodes] == [6, 3, 0]  # 3 x 1/3 of a GPU fit one GPU
    assert total_slots(nodes, d, 12) == 12
    cpu = plan(nodes, workers=88, torch_threads=0, use_gpus=False, workers_per_gpu=5)
    assert cpu == Demand(1) and total_slots(nodes, cpu, 88) == 88


def test_versions_and_the_mismatch_line() -> None:
    head = versions()
    assert set(head) == {"darlei", "mujoco"} and not head["darlei"].startswith("none")
    assert mismatch("ray:10.0.0.2/ab12cd", head, dict(head)) is None
    line = mismatch("ray:10.0.0.2/ab12cd", {"darlei": "0.1.0", "mujoco": "4.0.1"},
                    {"darlei": "0.1.0", "mujoco": "3.2.7"})
    assert line is not None and "\n" not in line
    assert "ray:10.0.0.2/ab12cd runs darlei 0.1.0 with MuJoCo 3.2.7" in line
    assert "the head darlei 0.1.0 with MuJoCo 4.0.1" in line


def test_a_job_goes_out_without_the_head_folder(tmp_path) -> None:
    run_dir = tmp_path / "the-run-dir"
    job = make_job(tiny(), 3, "<mujoco/>", name="g1",
                   out_dir=str(run_dir / "agents" / "g1"))
    wire = to_wire("darlei.execution.worker:train_job", job, None, "t")
    assert wire.collect and wire.work.out_dir is None
    assert str(tmp_path).encode() not in pickle.dumps(wire)
    assert b"the-run-dir" not in pickle.dumps(wire)
    plain = to_wire("m:f", {"kind": "echo"}, "cuda:0", "t")  # not a job with files
    assert not plain.collect and plain.work == {"kind": "echo"}

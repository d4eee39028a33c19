"""How many trainings a Ray cluster can hold: the arithmetic of nodes, threads and GPU shares.

Pure functions over plain node descriptions (no Ray import), so the rules are tested without a
cluster. A training asks a node for `Demand.cpus` CPUs (its torch and simulation threads) and,
on GPU nodes, `Demand.gpus` of one GPU; a node holds as many trainings as both fit.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

EPS = 1e-6
"""Slack for Ray's fixed-point resource arithmetic (5 x 0.2 GPU must fit one GPU)."""


@dataclass(frozen=True)
class NodeView:
    """One alive node of the cluster, as `ray.nodes()` describes it."""

    node_id: str
    """Ray's hex node id."""
    ip: str
    """The node manager's address."""
    cpus: float
    """CPUs the node offers to Ray (its `--num-cpus`)."""
    gpus: float
    """GPUs the node offers to Ray."""

    @property
    def name(self) -> str:
        """'ray:<ip>/<first 6 hex digits of the id>': the worker name stored per agent."""
        return f"ray:{self.ip}/{self.node_id[:6]}"


@dataclass(frozen=True)
class Demand:
    """The resources of one training."""

    cpus: int
    """CPU threads (Ray's num_cpus; fed into train.torch_threads and task.nthread)."""
    gpus: float = 0.0
    """Share of one GPU (1 / workers_per_gpu on GPU nodes; 0 on the CPU)."""


def alive_nodes(raw: Iterable[Mapping[str, Any]]) -> list[NodeView]:
    """The alive nodes of a `ray.nodes()` answer, in node id order."""
    out = []
    for n in raw:
        if not n.get("Alive"):
            continue
        res = n.get("Resources") or {}
        out.append(NodeView(str(n["NodeID"]), str(n.get("NodeManagerAddress", "?")),
                            float(res.get("CPU", 0.0)), float(res.get("GPU", 0.0))))
    return sorted(out, key=lambda v: v.node_id)


def plan(nodes: Iterable[NodeView], *, workers: int, torch_threads: int, use_gpus: bool,
         workers_per_gpu: int) -> Demand:
    """The demand of one training, fixed for the run from the cluster at its start.

    CPU: `torch_threads` if set, else the cluster's CPUs shared by the `workers` trainings (the
    local executor's rule, so one machine gives the same threads and the same results), never
    more than the largest node has. GPU (when asked and a node has a GPU): 1 / workers_per_gpu
    of a GPU, and the CPUs of a GPU node shared by the trainings its GPUs hold.
    """
    nodes = list(nodes)
    gpu_nodes = [n for n in nodes if n.gpus > 0]
    if use_gpus and gpu_nodes:
        share = 1.0 / max(1, workers_per_gpu)
        if torch_threads > 0:
            return Demand(torch_threads, share)
        per = min(int(n.cpus) // max(1, math.floor(n.gpus * workers_per_gpu + EPS))
                  for n in gpu_nodes)
        return Demand(max(1, per), share)
    if torch_threads > 0:
        return Demand(torch_threads)
    biggest = max((int(n.cpus) for n in nodes), default=1)
    total = int(sum(n.cpus for n in nodes))
    return Demand(max(1, min(biggest, total // max(1, workers))))


def capacity(node: NodeView, demand: Demand) -> int:
    """Trainings of `demand` that fit on `node` at once."""
    by_cpu = math.floor(node.cpus / demand.cpus + EPS) if demand.cpus > 0 else 0
    if demand.gpus <= 0:
        return by_cpu
    return min(by_cpu, math.floor(node.gpus / demand.gpus + EPS))


def total_slots(nodes: Iterable[NodeView], demand: Demand, workers: int) -> int:
    """Slots of the whole cluster, capped by `workers`."""
    return min(workers, sum(capacity(n, demand) for n in nodes))


def describe(nodes: Iterable[NodeView]) -> str:
    """'ray:10.0.0.1/ab12cd (16 CPUs), ray:10.0.0.2/ef34ab (8 CPUs, 2 GPUs)' for messages."""
    parts = []
    for n in nodes:
        gpus = f", {n.gpus:g} GPUs" if n.gpus else ""
        parts.append(f"{n.name} ({n.cpus:g} CPUs{gpus})")
    return ", ".join(parts) or "no alive node"

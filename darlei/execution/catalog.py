"""darlei's own executors, registered in `darlei.registry.EXECUTORS` (`darlei evolve --executor`).

An executor's builder takes the run's config (and, for Ray, the cluster's address) and returns
an `Executor` (darlei/execution/executors.py): `local` runs worker processes here, `ray` runs
Ray tasks on a local instance or a cluster (docs/cluster.md).
"""

from __future__ import annotations

from darlei import config as cfg
from darlei.execution.executors import Executor, local_executor
from darlei.registry import EXECUTORS, Entry


def _ray(config: cfg.RunConfig, address: str | None = None) -> Executor:
    from darlei.execution.ray_executor import ray_executor  # lazy: Ray is an extra

    return ray_executor(config, address=address)


EXECUTORS.add(Entry("local", local_executor, "worker processes on this machine (GPUs with "
                    "evolution.gpus)"))
EXECUTORS.add(Entry("ray", _ray, "Ray tasks on a local instance or a cluster (--ray-address)",
                    info={"address": True}))

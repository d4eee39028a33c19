"""The one builder of a task from a training job: the CLI, the workers, the benchmarks, the
sweeps, films and the gymnasium env all build their task here, so a job trains, plays and is
measured on the same task."""

from __future__ import annotations

import dataclasses

import torch

from darlei.contracts.job import TrainJob


def build_task(job: TrainJob, *, num_envs: int | None = None, seed: int | None = None,
               device: torch.device | str = "cpu", **task_fields: object):
    """The LocomotionTask of `job`'s creature and task section (its world included), with
    `num_envs` envs (default the section's), drawn from `seed` (default the job's), on `device`;
    `task_fields` replace other fields of the section (a film's single, collision-free env)."""
    from darlei.tasks.locomotion import LocomotionTask  # lazy: the task imports MuJoCo

    fields = dict(task_fields)
    if num_envs is not None:
        fields["num_envs"] = num_envs
    cfg = dataclasses.replace(job.config.task, **fields) if fields else job.config.task
    return LocomotionTask(job.xml, cfg, job.seed if seed is None else seed,
                          device=torch.device(device))

"""What a VectorEnv is made of: a creature's MJCF from any body, and the batched task on it.

`build_task` makes the task through darlei's one builder (darlei/tasks/build.py) from the job
`darlei.rl.train.train` would run (the config's training task, its device and torch threads),
so that an outside learner steps exactly what darlei's PPO steps.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from darlei.config import RunConfig
from darlei.rl.device import resolve_device
from darlei.threads import torch_threads

if TYPE_CHECKING:
    from darlei.morphology.genome import Genome
    from darlei.tasks.locomotion import LocomotionTask

def body_xml(body: Genome | str | Path | None, config: RunConfig) -> str:
    """The MJCF of `body`: a UNIMAL genome (built with the config's morphology), MJCF or genome
    JSON text, a path to an MJCF or genome JSON file, or None (the packaged quadruped). A body
    brought as MJCF whose own timestep the task replaces gets a `RetimedWarning` saying so."""
    from darlei.morphology.model_file import read_body
    from darlei.tasks.body import warn_if_retimed

    name, xml, mjcf = read_body(body, config.morphology)
    if mjcf:
        warn_if_retimed(xml, config.task, name, stacklevel=3)  # the caller of make_vec_env
    return xml


def build_task(xml: str, config: RunConfig, seed: int, device: str | None = None
               ) -> LocomotionTask:
    """The batched task `darlei.rl.train.train` would train `xml` on with this config and
    training seed; `device` None takes `train.device`."""
    from darlei.contracts.job import make_job
    from darlei.tasks.build import build_task as task_of_job  # lazy: the task imports MuJoCo

    dev = resolve_device(device or config.train.device)
    with torch_threads(config.train.torch_threads):
        return task_of_job(make_job(config, seed, xml), device=dev)

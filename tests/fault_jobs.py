"""Faults of the machine made for real inside a process, for the tests of how darlei tells them
from a body's: an allocation MuJoCo cannot make under a real address-space limit, descriptors
run out under a real RLIMIT_NOFILE, and libgomp dying when torch cannot start its threads.

Each lowers a limit of its own process and puts it back (a worker serves more jobs after), and
each job function here has the executor's signature (work, device, report).
"""

from __future__ import annotations

import os
import resource
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

QUADRUPED = Path(__file__).resolve().parent.parent / "darlei" / "assets" / "quadruped.xml"


def vm_size() -> int:
    """This process's address space now, in bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmSize")


@contextmanager
def limit(which: int, soft: int) -> Iterator[None]:
    """The soft limit `which` lowered to `soft` inside the block (the hard one stays)."""
    old = resource.getrlimit(which)
    resource.setrlimit(which, (soft, old[1]))
    try:
        yield
    finally:
        resource.setrlimit(which, old)


def big_arena_xml() -> str:
    """The packaged quadruped asking MuJoCo for a 4 GB arena."""
    return QUADRUPED.read_text().replace('<mujoco model="quadruped">',
                                         '<mujoco model="quadruped"><size memory="4G"/>', 1)


def out_of_memory() -> None:
    """darlei's own loading of a body, where MuJoCo cannot allocate (256 MB to spare)."""
    from darlei import config as cfg
    from darlei.tasks.body import load_task_body

    xml = big_arena_xml()
    with limit(resource.RLIMIT_AS, vm_size() + 256 * 2**20):
        load_task_body(xml, cfg.preset("smoke").task)


def out_of_descriptors() -> None:
    """Files opened until the lowered RLIMIT_NOFILE refuses one (EMFILE)."""
    opened: list[Any] = []
    try:
        with limit(resource.RLIMIT_NOFILE, len(os.listdir("/proc/self/fd")) + 4):
            while True:
                opened.append(open(os.devnull))  # noqa: SIM115 - closed below
    finally:
        for f in opened:
            f.close()


def libgomp_death() -> None:
    """torch's OpenMP pool started with 4 MB of address space to spare: libgomp prints
    'Thread creation failed' and exits the process with status 1."""
    import torch

    torch.set_num_threads(2)
    with limit(resource.RLIMIT_AS, vm_size() + 4 * 2**20):
        float((torch.ones(10**6) * 2).sum())


def memory_always(work: Any, device: str | None, report: Any) -> Any:
    """A training job that meets an out-of-memory every time."""
    out_of_memory()
    raise AssertionError("MuJoCo allocated a 4 GB arena under the limit")


def memory_once(work: Any, device: str | None, report: Any) -> Any:
    """A training job that meets an out-of-memory on each agent's first attempt, then trains."""
    from darlei.execution.worker import train_job

    marker = Path(work.out_dir) / "met-out-of-memory"
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
        out_of_memory()
    return train_job(work, device, report)

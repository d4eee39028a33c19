"""A fixed list of trainings on an executor, every slot kept busy: the loop that `darlei noise`
and `darlei evaluate` share (the evolution engine has its own, which breeds as it goes).

Each outcome is handed to the caller as it arrives, so the caller stores it at once and a
rerun resumes from the store. A fault of the machine puts its training back in the queue
after a pause, as in an evolution; a full disk, or a machine that keeps failing, stops the
batch with a ResourceError (`execution/backoff.py`): the CLI turns it into exit 75, and the
rerun trains what is missing.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from darlei import config as cfg
from darlei.contracts.job import TrainJob
from darlei.execution.backoff import MachineFaults
from darlei.execution.executors import Executor, Job, Outcome


@dataclass(frozen=True)
class Planned:
    """One training of the batch."""

    name: str
    """Its key on the executor, unique in the batch."""
    job: TrainJob
    label: str
    """How messages name it ("c00014 on patrol seed 1")."""


@dataclass(frozen=True)
class Progress:
    """How far a batch is (this invocation's trainings only)."""

    done: int
    """Trainings finished (done or failed) since it started."""
    total: int
    """Trainings it had to do."""
    running: int
    steps_done: int
    """Env steps of the finished trainings (their budget) and of the running ones so far."""
    steps_total: int
    elapsed_s: float
    steps_per_s: float | None
    """Env steps per second since the start (None before any was measured)."""

    @property
    def eta_s(self) -> float | None:
        if not self.steps_per_s:
            return None
        return max(0.0, self.steps_total - self.steps_done) / self.steps_per_s


def worker_config(config: cfg.RunConfig, threads: int) -> cfg.RunConfig:
    """`config` with the executor's per-worker CPU threads (`threads`, 0: leave as is) in the
    torch and simulation thread counts that are 0 (automatic); a count the user set stays."""
    if threads and config.train.torch_threads == 0:
        config = cfg.set_path(config, "train.torch_threads", threads)
    if threads and config.task.nthread == 0:
        config = cfg.set_path(config, "task.nthread", threads)
    return config


def run_batch(executor: Executor, planned: Sequence[Planned],
              on_outcome: Callable[[Planned, Outcome], None],
              on_progress: Callable[[Progress], None] | None = None,
              faults: MachineFaults | None = None,
              on_event: Callable[[str], None] | None = None) -> None:
    """Train everything in `planned`; `on_outcome` stores each result as it arrives.

    A machine fault puts its training back at the head of the queue (`on_event` hears why);
    raises ResourceError (the machine's errno) when `faults` says the batch must stop, after
    the outcomes before it were handed over; the executor's context stops the rest.
    """
    faults = faults or MachineFaults()
    start = time.time()
    queue, running = list(planned), {}
    total_steps = sum(p.job.config.train.total_steps for p in planned)
    finished, finished_steps = 0, 0
    while queue or running:
        while queue and not faults.wait_s() and executor.free_slots() > 0:
            item = queue.pop(0)
            executor.submit(Job(item.name, item.job))
            running[item.name] = item
        if not running and faults.wait_s():  # paused after a machine fault, nothing runs
            time.sleep(min(faults.wait_s(), 1.0))
            continue
        for o in executor.wait(1.0):
            item = running.pop(o.agent_id)
            if o.machine_errno:  # not the training's fault: again, after a pause
                note = faults.fault(o.machine_errno, o.error or "", item.label)
                queue.insert(0, item)
                if on_event is not None:
                    on_event(note)
                continue
            if o.ok:
                faults.success()
            finished += 1
            finished_steps += item.job.config.train.total_steps
            on_outcome(item, o)
        if on_progress is not None:
            live = executor.progress()
            done = finished_steps + sum(
                min(p.env_steps, item.job.config.train.total_steps)
                for name, item in running.items() if (p := live.get(name)) is not None)
            elapsed = time.time() - start
            on_progress(Progress(finished, len(planned), len(running), done, total_steps,
                                 elapsed, done / elapsed if done and elapsed > 0 else None))

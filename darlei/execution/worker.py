"""What runs inside a worker process: the loop that receives jobs, and the training job itself.

This module imports nothing heavy at the top: a worker sets its environment (OMP_WAIT_POLICY,
CUDA_VISIBLE_DEVICES) before torch or MuJoCo are loaded by the first job.

Messages on the pipe, all plain typed values: the engine sends `(work, device)` or None (stop);
the worker answers with any number of `JobProgress` and then one `Reply` per job.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import shutil
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

ReportFn = Callable[[int, int, float], None]
"""report(env_steps done, env_steps in all, env steps per second) from inside a job."""

JobFn = Callable[[Any, "str | None", ReportFn], Any]
"""A job function: (work, torch device of the slot or None, report) -> result."""

TRAIN_JOB = "darlei.execution.worker:train_job"
"""The default job function: train one creature."""


@dataclass(frozen=True)
class JobProgress:
    """How far a running job is, as its last report said."""

    env_steps: int
    """Env steps done."""
    total_steps: int
    """Env steps the job will do in all."""
    steps_per_s: float
    """Its measured throughput so far."""
    at: float = 0.0
    """Unix time of the report."""


@dataclass(frozen=True)
class Reply:
    """How a job ended inside the worker."""

    ok: bool
    """The job function returned normally."""
    result: Any = None
    """What it returned (ok only)."""
    error: str = ""
    """One-line reason (not ok)."""
    retry: bool = False
    """The failure is of the attempt (a crash), not of the creature."""
    machine_errno: int = 0
    """The errno of a fault of the machine (`darlei.faults.MACHINE`): the job goes back to the
    queue without spending the creature's retries."""
    detail: str = ""
    """A crash's traceback, for the agent's crash log (the engine writes it)."""


def load_target(target: str) -> JobFn:
    """The function named 'module:function'."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


ORPHANED = 3
"""Exit status of a worker whose engine is gone."""


def _watch_parent(parent_pid: int) -> None:
    """Exit when the engine is gone (e.g. SIGKILL-ed), so no orphan keeps training."""
    while True:
        if os.getppid() != parent_pid:
            os._exit(ORPHANED)
        time.sleep(0.5)


def _send(conn: Connection, message: Any) -> None:
    """Send to the engine; if it is gone (its end of the pipe closed, a killed engine), exit at
    once and quietly: the job's result has no one to go to, and a BrokenPipeError traceback
    of an orphan would land in the terminal after the engine's own last line."""
    try:
        conn.send(message)
    except (BrokenPipeError, ConnectionResetError):
        os._exit(ORPHANED)


def _die_with_parent(parent_pid: int) -> None:
    """SIGKILL this worker the moment its engine is gone (Linux's PR_SET_PDEATHSIG), so no
    worker outlives it by the watcher's poll; the watcher stays for other systems."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return
    pr_set_pdeathsig = 1
    try:
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # gone before the request was made
        os._exit(ORPHANED)


def worker_main(conn: Connection, env: dict[str, str], target: str, parent_pid: int,
                stderr: Connection | None = None) -> None:
    """Serve jobs from `conn` until it sends None or closes; one Reply per job. `stderr`: the
    pipe this process's stderr goes to (the engine relays it and keeps its last words)."""
    from darlei.threads import quiet_full_disk_in_threads

    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # the engine's to handle
        signal.signal(signum, signal.SIG_IGN)  # (sent to the process group, they reach us too)
    if stderr is not None:
        os.dup2(stderr.fileno(), 2)
        stderr.close()
    _die_with_parent(parent_pid)
    quiet_full_disk_in_threads()  # the job meets it too and replies with the errno
    os.environ.update(env)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    fn = load_target(target)
    last = [0.0]

    def report(env_steps: int, total: int, sps: float) -> None:
        now = time.time()
        if now - last[0] >= 1.0 or env_steps >= total:  # at most one message a second
            last[0] = now
            _send(conn, JobProgress(int(env_steps), int(total), float(sps), now))

    while True:
        try:
            message = conn.recv()
        except (EOFError, ConnectionResetError):
            return
        if message is None:
            return
        work, device = message
        _send(conn, run_guarded(fn, work, device, report))


def run_guarded(fn: JobFn, work: Any, device: str | None, report: ReportFn) -> Reply:
    """fn(work, device, report) as a Reply.

    A fault of the machine (`darlei.faults`: memory, threads, descriptors, disk) is neither the
    creature's nor the attempt's: the reply names its errno. Otherwise a DarleiError (an
    unstable creature, a bad genome or model) is a property of the creature: retrying gives the
    same answer, so it is final. Anything else is a crash of this attempt, worth a bounded
    retry.
    """
    from darlei.errors import DarleiError, ResourceError
    from darlei.faults import machine_errno, what

    try:
        return Reply(ok=True, result=fn(work, device, report))
    except Exception as e:  # the process boundary: any crash is reported, not lost
        code = machine_errno(e)
        if code:  # the machine's, whatever library raised it
            if isinstance(e, ResourceError):
                error = _line(str(e))
            elif isinstance(e, OSError) and e.errno == code and e.filename:
                error = f"{os.strerror(code)} writing {e.filename}"
            else:
                error = f"{what(code)} ({type(e).__name__}: {_line(str(e))})"
            return Reply(ok=False, retry=True, machine_errno=code, error=error,
                         detail=traceback.format_exc())
        if isinstance(e, DarleiError):
            return Reply(ok=False, retry=False, error=f"{type(e).__name__}: {_line(str(e))}")
        return _crash(e)


def _crash(e: BaseException) -> Reply:
    """A crash of this attempt: one line for the engine's display and the store, and the
    traceback for the agent's crash log (printed here it would break into the live display)."""
    where = traceback.extract_tb(e.__traceback__)[-1]
    return Reply(ok=False, retry=True,
                 error=f"{type(e).__name__}: {_line(str(e))} "
                       f"(at {Path(where.filename).name}:{where.lineno})",
                 detail=traceback.format_exc())


def _line(text: str) -> str:
    return " ".join(text.split())[:300]


def train_job(work: Any, device: str | None, report: ReportFn) -> Any:
    """A TrainJob trained into its out_dir (cleared of a lost attempt's files first)."""
    from darlei.contracts.job import TrainJob
    from darlei.rl.train import train
    from darlei.store.artifacts import TRAINING_ARTIFACTS

    job: TrainJob = work
    if device is not None:
        job = dataclasses.replace(job, device=device)
    if job.out_dir is not None:
        out = Path(job.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name in TRAINING_ARTIFACTS:
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / "tb", ignore_errors=True)
    return train(job, on_progress=report)

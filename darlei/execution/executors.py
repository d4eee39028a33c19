"""Where trainings run: the Executor interface and its local worker-process implementation.

The engine drives an executor from one thread: `submit` a job to a free slot, `wait` for
outcomes, and read how far the running jobs are (`progress`). An outcome is always delivered for
every submitted job — a result, a training that raised, a worker process that died (SIGKILL, out
of memory), or a job past its time limit — so the engine never waits forever on a lost worker
(upstream DARLEI's engine hung when a worker died). Time limits are measured on the monotonic
clock: a jump of the wall clock kills no healthy training (wall-clock times are for records). Jobs and results are typed values (for
training: `TrainJob` in, `TrainResult` out); a Ray executor can implement the same methods over
`ray.remote` tasks and `ray.wait`.
"""

from __future__ import annotations

import contextlib
import errno
import multiprocessing as mp
import os
import signal
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

from darlei import config as cfg
from darlei.errors import RunError
from darlei.execution.worker import TRAIN_JOB, JobProgress, Reply, worker_main
from darlei.faults import words_errno


@dataclass(frozen=True)
class Job:
    """Everything one training needs; workers share nothing else."""

    agent_id: str
    """Agent being trained."""
    work: Any
    """What the job function receives (for training: a `darlei.contracts.job.TrainJob`)."""


@dataclass(frozen=True)
class Outcome:
    """How one submitted job ended."""

    agent_id: str
    """Agent the job trained."""
    worker: str
    """Slot that ran it."""
    ok: bool
    """The job function returned normally."""
    result: Any = None
    """What it returned (ok only; for training a `darlei.contracts.result.TrainResult`)."""
    artifacts: dict[str, bytes] = field(default_factory=dict)
    """Files the job made where the engine cannot see them (a remote node), by path relative
    to the agent's folder; the engine writes them there. Empty for local workers, which write
    the agent's folder themselves."""
    error: str | None = None
    """One-line reason (not ok)."""
    retry: bool = False
    """The failure is of the attempt (crash, dead worker, timeout), not of the creature."""
    machine_errno: int = 0
    """A fault of the machine (`darlei.faults.MACHINE`: memory, threads, descriptors, a full
    disk), not of the attempt nor the creature: the job goes back to the queue."""
    detail: str = ""
    """A crash's traceback (`worker.Reply.detail`), kept in the agent's crash log."""
    started_at: float = 0.0
    """Unix time the job was sent to its worker."""
    finished_at: float = field(default_factory=time.time)
    """Unix time the outcome was seen."""


@dataclass(frozen=True)
class Handle:
    """A submitted job: which slot runs it and since when."""

    job: Job
    worker: str
    device: str | None
    started_at: float
    """Unix time it was sent (for the records)."""
    started_mono: float = field(default_factory=time.monotonic)
    """time.monotonic() then: what its time limit is measured from."""


class Executor(ABC):
    """Runs jobs on a fixed number of slots."""

    @property
    @abstractmethod
    def slots(self) -> int:
        """How many jobs can run at once."""

    @abstractmethod
    def free_slots(self) -> int:
        """Slots without a job."""

    @abstractmethod
    def submit(self, job: Job) -> Handle:
        """Start `job` on a free slot (RunError if none is free)."""

    @abstractmethod
    def wait(self, timeout: float) -> list[Outcome]:
        """Outcomes of jobs that ended, waiting up to `timeout` seconds for the first one."""

    @abstractmethod
    def cancel(self, agent_id: str) -> bool:
        """Stop the job of `agent_id` without an outcome; False if it is not running."""

    @abstractmethod
    def shutdown(self) -> None:
        """Stop every worker (running jobs are abandoned)."""

    def progress(self) -> dict[str, JobProgress]:
        """The last progress report of each running job that sent one, by agent id."""
        return {}

    @property
    def threads_per_worker(self) -> int:
        """CPU threads one training may use (its torch and simulation threads); 0: the
        config decides."""
        return 0

    def waiting_for(self) -> str | None:
        """Why no job can start now, when the executor knows (a cluster with no node that can
        hold one); None when a slot is free or the reason is unknown."""
        return None

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


@dataclass
class _Slot:
    name: str
    device: str | None
    env: dict[str, str]
    process: BaseProcess | None = None
    conn: Connection | None = None
    handle: Handle | None = None
    progress: JobProgress | None = None
    stderr: LastWords | None = None


class LastWords:
    """A worker's stderr, relayed line by line to this process's by a thread, with its last
    bytes kept: a worker that dies of a fault in C (libgomp's "Thread creation failed", a C++
    abort on std::bad_alloc) leaves its reason there and nowhere else. Lines that name a fault
    of the machine are kept, not relayed: the engine says it in its own one line."""

    KEEP = 4096

    def __init__(self, conn: Connection) -> None:
        self._conn = conn
        self._tail = b""
        self._thread = threading.Thread(target=self._relay, name="darlei-worker-stderr",
                                        daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        fd, line = self._conn.fileno(), b""
        try:
            while data := os.read(fd, 65536):
                self._tail = (self._tail + data)[-self.KEEP:]
                *whole, line = (line + data).split(b"\n")
                shown = [w for w in whole if not words_errno(w.decode(errors="replace"))]
                if shown:
                    with contextlib.suppress(OSError):
                        os.write(2, b"".join(w + b"\n" for w in shown))
        except OSError:
            pass
        finally:
            if line and not words_errno(line.decode(errors="replace")):
                with contextlib.suppress(OSError):
                    os.write(2, line)
            self._conn.close()

    def words(self, wait_s: float = 2.0) -> str:
        """What the worker wrote last, once it is gone (waiting up to `wait_s` for the pipe to
        be drained)."""
        self._thread.join(wait_s)
        return self._tail.decode(errors="replace")


def placements(workers: int, gpus: tuple[int, ...], workers_per_gpu: int
               ) -> list[tuple[str, str | None, dict[str, str]]]:
    """(slot name, torch device, extra env) per slot: round-robin over GPUs, or CPU workers.

    With GPUs each worker sees only its own GPU (CUDA_VISIBLE_DEVICES), as in DARLEI, and
    trains on "cuda:0" inside its process; `workers` is then len(gpus) x workers_per_gpu.
    """
    if gpus:
        if workers_per_gpu < 1:
            raise RunError(f"workers per GPU must be >= 1, got {workers_per_gpu}")
        out = []
        for i in range(len(gpus) * workers_per_gpu):
            gpu = gpus[i % len(gpus)]
            out.append((f"cuda:{gpu}/{i // len(gpus)}", "cuda:0",
                        {"CUDA_VISIBLE_DEVICES": str(gpu)}))
        return out
    if workers < 1:
        raise RunError(f"workers must be >= 1, got {workers}")
    return [(f"cpu:{i}", None, {}) for i in range(workers)]


class LocalExecutor(Executor):
    """W persistent worker processes (spawned, so no torch or MuJoCo state is forked).

    A worker that dies is noticed through its process sentinel and replaced on the next submit;
    its job is reported with retry=True. `job_timeout_s` > 0 kills a job that runs longer.
    """

    def __init__(self, workers: int = 1, *, gpus: tuple[int, ...] = (), workers_per_gpu: int = 1,
                 job_timeout_s: float = 0.0, target: str = TRAIN_JOB) -> None:
        self._ctx = mp.get_context("spawn")
        self._target = target
        self._timeout = job_timeout_s
        base = {"OMP_WAIT_POLICY": "PASSIVE"}
        self._slots = [_Slot(name, device, {**base, **env})
                       for name, device, env in placements(workers, gpus, workers_per_gpu)]

    @property
    def slots(self) -> int:
        return len(self._slots)

    @property
    def threads_per_worker(self) -> int:
        """CPU cores per worker (at least 1): the torch and simulation threads of each."""
        return max(1, (os.cpu_count() or 1) // len(self._slots))

    def free_slots(self) -> int:
        return sum(1 for s in self._slots if s.handle is None)

    def pids(self) -> dict[str, int]:
        """Process id of each slot's live worker, by agent id of the job it runs."""
        return {s.handle.job.agent_id: s.process.pid for s in self._slots
                if s.handle is not None and s.process is not None and s.process.pid is not None}

    def submit(self, job: Job) -> Handle:
        slot = next((s for s in self._slots if s.handle is None), None)
        if slot is None:
            raise RunError("no free worker slot")
        if slot.process is None or not slot.process.is_alive():
            self._start(slot)
        assert slot.conn is not None
        slot.handle = Handle(job, slot.name, slot.device, time.time())
        slot.progress = None
        with contextlib.suppress(BrokenPipeError, OSError):
            slot.conn.send((job.work, slot.device))  # if the worker died, its sentinel tells
        return slot.handle

    def progress(self) -> dict[str, JobProgress]:
        return {s.handle.job.agent_id: s.progress for s in self._slots
                if s.handle is not None and s.progress is not None}

    def _start(self, slot: _Slot) -> None:
        self._stop(slot, graceful=False)
        parent, child = self._ctx.Pipe(duplex=True)
        err_read, err_write = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=worker_main, name=f"darlei-worker-{slot.name}",
                                 args=(child, slot.env, self._target, os.getpid(), err_write),
                                 daemon=True)
        with _sigint_ignored():  # inherited through exec: a Ctrl-C while the worker is still
            proc.start()         # importing is the engine's, not a traceback of the worker
        child.close()
        err_write.close()
        slot.process, slot.conn, slot.stderr = proc, parent, LastWords(err_read)

    def wait(self, timeout: float) -> list[Outcome]:
        busy = [s for s in self._slots if s.handle is not None]
        if not busy:
            time.sleep(max(0.0, timeout))
            return []
        limit = timeout
        if self._timeout > 0:
            first_end = min(s.handle.started_mono for s in busy) + self._timeout  # type: ignore[union-attr]
            limit = max(0.0, min(timeout, first_end - time.monotonic()))
        objs: list[Any] = [s.conn for s in busy] + [s.process.sentinel for s in busy]  # type: ignore[union-attr]
        wait(objs, limit)
        return [o for s in busy if (o := self._check(s)) is not None]

    def _check(self, slot: _Slot) -> Outcome | None:
        handle = slot.handle
        assert handle is not None and slot.conn is not None and slot.process is not None
        reply: Reply | None = None
        try:
            while reply is None and slot.conn.poll():
                message = slot.conn.recv()
                if isinstance(message, JobProgress):
                    slot.progress = message
                else:
                    reply = message
        except (EOFError, OSError):
            reply = None
        base = {"agent_id": handle.job.agent_id, "worker": slot.name,
                "started_at": handle.started_at}
        if reply is not None:
            slot.handle = slot.progress = None
            if reply.ok:
                return Outcome(ok=True, result=reply.result, **base)
            return Outcome(ok=False, error=reply.error, retry=reply.retry,
                           machine_errno=reply.machine_errno, detail=reply.detail, **base)
        if not slot.process.is_alive():
            code = slot.process.exitcode
            words = slot.stderr.words() if slot.stderr is not None else ""
            slot.handle = None
            self._stop(slot, graceful=False)
            machine, why = death_of(code, words)
            return Outcome(ok=False, retry=True, machine_errno=machine, detail=words,
                           error=f"worker {slot.name} died ({_exit(code)}){why}", **base)
        if self._timeout > 0 and time.monotonic() - handle.started_mono > self._timeout:
            slot.handle = None
            self._stop(slot, graceful=False)
            return Outcome(ok=False, retry=True,
                           error=f"training ran past job_timeout_s={self._timeout:g} s", **base)
        return None

    def cancel(self, agent_id: str) -> bool:
        for s in self._slots:
            if s.handle is not None and s.handle.job.agent_id == agent_id:
                s.handle = None
                self._stop(s, graceful=False)
                return True
        return False

    def _stop(self, slot: _Slot, *, graceful: bool) -> None:
        proc, conn = slot.process, slot.conn
        slot.process = slot.conn = None
        if proc is None:
            return
        if graceful and proc.is_alive() and conn is not None:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(None)
            proc.join(5.0)
        if proc.is_alive():
            proc.kill()
            proc.join(5.0)
        if conn is not None:
            conn.close()

    def shutdown(self) -> None:
        for s in self._slots:
            self._stop(s, graceful=s.handle is None)
            s.handle = None


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored in this process for the block (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def death_of(exitcode: int | None, words: str) -> tuple[int, str]:
    """(the machine fault a worker's death was, 0 if none; what to add to its message) from
    its exit code and last words. SIGKILL is the kernel's out-of-memory killer or a kill from
    outside, never the body; a death whose last words name a fault of the machine is that."""
    lines = [line.strip() for line in words.splitlines() if line.strip()]
    for line in reversed(lines[-8:]):
        found = words_errno(line)
        if found:
            return found, f": {line[:200]}"
    if exitcode == -signal.SIGKILL:
        return errno.ENOMEM, " (the kernel's out-of-memory killer, or a kill from outside)"
    return 0, ""


def _exit(code: int | None) -> str:
    if code is None:
        return "no exit code"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def local_executor(config: cfg.RunConfig) -> Executor:
    """The default executor of a config: local worker processes (GPU placement if gpus)."""
    ev = config.evolution
    return LocalExecutor(ev.workers, gpus=ev.gpus, workers_per_gpu=ev.workers_per_gpu,
                         job_timeout_s=ev.job_timeout_s)

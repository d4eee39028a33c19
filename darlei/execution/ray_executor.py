"""Trainings as Ray tasks on a cluster whose nodes come and go (`darlei evolve --executor ray`).

The executor keeps its own view of the cluster, refreshed from `ray.nodes()` every few
seconds: a node that joins first runs a version probe (`ray_probe.py`, pinned to it) and takes
trainings only once its darlei and MuJoCo match the head's; a node that leaves is forgotten. Every
training is a task pinned to one checked node (NodeAffinitySchedulingStrategy, soft=False) with
`num_cpus` = its threads and `num_gpus` = 1 / workers_per_gpu on GPU nodes, so the executor knows
where each runs, counts slots per node exactly, and names the node in `Handle.worker`
('ray:<ip>/<id>'). Ray does not retry anything (max_retries=0): a task whose worker process or
node dies comes back as an error, reported as an Outcome with retry=True, and the engine decides
(bounded by evolution.max_retries). Progress reports go through a small actor on the head's node.
The task's body is `ray_remote.run_on_node`: no path of the run directory goes out, the files
come back as bytes, and the engine writes them (docs/cluster.md).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import socket
import time
import uuid
from dataclasses import dataclass
from typing import Any

from darlei import config as cfg
from darlei.errors import RunError, one_line
from darlei.execution.executors import Executor, Handle, Job, Outcome
from darlei.execution.ray_nodes import (
    Demand,
    NodeView,
    alive_nodes,
    capacity,
    describe,
    plan,
    total_slots,
)
from darlei.execution.worker import TRAIN_JOB, JobProgress

log = logging.getLogger(__name__)

INSTALL = "pip install 'darlei[ray]'"
"""How to get Ray (an optional extra: the default install and the local executor need none)."""

REFRESH_S = 2.0
"""Seconds between two looks at the cluster's node list."""

START_WAIT_S = 60.0
"""How long the start waits for the first nodes' probes before it gives up."""

TASK_ENV = {"OMP_WAIT_POLICY": "PASSIVE"}
"""Environment of the Ray worker processes that train (set before torch loads)."""


def require_ray() -> Any:
    """The `ray` module, or RunError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RunError(f"--executor ray needs Ray: {INSTALL}") from None
    return ray


HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""HTTP/2's client preface and an empty SETTINGS frame: a gRPC server (Ray's GCS) answers with
a SETTINGS frame of its own."""


def check_address(address: str | None, timeout_s: float = 5.0) -> None:
    """RunError now, within about 2 x `timeout_s`, unless Ray's GCS could be at a 'HOST:PORT'
    address: nothing listens there, or what listens does not answer as a gRPC server (an HTTP
    server, a database, a silent port). Ray itself retries such an address for minutes.
    'auto', 'local' and 'ray://' client addresses are left to Ray."""
    if address is None or address in ("auto", "local") or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise RunError(f"--ray-address {address!r} must be HOST:PORT (the head's GCS port, "
                       "6379 by default), auto, or ray://HOST:PORT")
    try:
        conn = socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s)
    except OSError as e:
        raise RunError(f"no Ray cluster answers at {address} ({e.strerror or e}): start its "
                       "head with `ray start --head` or check the address") from None
    with conn:
        try:
            conn.sendall(HTTP2_HELLO)
            answer = conn.recv(9)
        except OSError as e:  # a timeout included: it listens and says nothing
            answer = b""
            why = (f"it did not answer a gRPC greeting within {timeout_s:g} s"
                   if isinstance(e, TimeoutError) else f"a gRPC greeting failed: {e.strerror or e}")
        else:
            why = ("it closed the connection at a gRPC greeting" if not answer
                   else "it answered a gRPC greeting in another protocol")
    if len(answer) < 4 or answer[3] != 0x04:  # not an HTTP/2 SETTINGS frame
        raise RunError(f"something listens at {address} but it is not a Ray cluster ({why}): "
                       "give the head's GCS port (6379 by default; `ray status` on the head "
                       "shows the address)")


class Connection:
    """This process's connection to Ray, made by `connect`: `close()` disconnects, and ends
    what is left of a local instance it started (`ray_reaper`: also when the engine is
    killed)."""

    def __init__(self, reaper: Any = None) -> None:
        self._reaper = reaper

    def close(self) -> None:
        ray = require_ray()
        if ray.is_initialized():
            ray.shutdown()
        if self._reaper is not None:
            self._reaper.release()
            self._reaper = None


def connect(address: str | None) -> Connection | None:
    """Join the cluster at `address`, or start a local Ray instance (None); the connection if
    this call connected (so shutdown disconnects), None if this process already was."""
    ray = require_ray()
    if ray.is_initialized():
        return None
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage-stats banner
    kwargs: dict[str, Any] = {"logging_level": logging.ERROR, "log_to_driver": False}
    if address is None:  # 'local': a new instance even if `ray start` runs on this machine
        kwargs.update(address="local", num_cpus=os.cpu_count() or 1, include_dashboard=False)
    else:
        kwargs["address"] = address
    check_address(address)
    reaper = None
    if address is None:
        from darlei.execution.ray_reaper import Reaper

        reaper = Reaper()
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
        if reaper is not None:
            reaper.release()
        where = f"connect to the Ray cluster at {address}" if address else "start Ray here"
        raise RunError(f"cannot {where}: {one_line(e)}") from None
    _quiet_driver_messages()
    return Connection(reaper)


def _quiet_driver_messages() -> None:
    """Send the raylet's messages to the driver ('a worker died...') to this module's logger.

    Ray prints them on stdout from a thread of every driver, even with log_to_driver=False,
    where `darlei evolve --json` writes its summary; the engine reports each such failure as
    an event of its own. The name is Ray-internal: if it moves, the messages stay on stdout.
    """
    from ray._private import worker as ray_worker

    original = getattr(ray_worker, "print_to_stdstream", None)
    if original is None or getattr(original, "darlei_quiet", False):
        return

    def to_log(data: dict[str, Any], ignore_prefix: bool = False) -> None:
        for line in data.get("lines", ()):
            log.info("ray (%s): %s", data.get("pid", "?"), line)

    to_log.darlei_quiet = True  # type: ignore[attr-defined]
    ray_worker.print_to_stdstream = to_log


@dataclass
class _Node:
    view: NodeView
    probe: Any = None
    """ObjectRef of the version probe while it runs."""
    ready: bool = False
    """The probe answered with the head's versions: trainings may go here."""
    refused: bool = False
    """The probe answered with other versions: nothing goes here."""
    running: int = 0


@dataclass
class _Running:
    handle: Handle
    ref: Any
    node_id: str
    token: str


@dataclass(frozen=True)
class Timing:
    """When one training crossed each boundary (for the overhead benchmark)."""

    agent_id: str
    node: str
    submitted_at: float
    """Head clock: `submit` returned."""
    started_at: float
    """Node clock: the job function was called."""
    finished_at: float
    """Node clock: its files were read back."""
    seen_at: float
    """Head clock: `wait` handed the outcome to the engine."""


class RayExecutor(Executor):
    """Runs jobs as Ray tasks on the checked nodes of a cluster (see the module docstring).

    `workers` caps the slots (the cluster may hold fewer); `torch_threads` > 0 fixes the CPUs
    of one training, else `ray_nodes.plan` shares the cluster's CPUs at the start by `workers`.
    `use_gpus` puts trainings on GPU nodes (1 / workers_per_gpu of a GPU each) when the
    cluster has any. `target` is the job function ('module:function'), as for LocalExecutor.
    """

    def __init__(self, *, address: str | None = None, workers: int = 1,
                 torch_threads: int = 0, use_gpus: bool = True, workers_per_gpu: int = 1,
                 job_timeout_s: float = 0.0, target: str = TRAIN_JOB,
                 start_wait_s: float = START_WAIT_S) -> None:
        if workers < 1:
            raise RunError(f"workers must be >= 1, got {workers}")
        self._ray = require_ray()
        self._cap = workers
        self._timeout = job_timeout_s
        self._target = target
        self._nodes: dict[str, _Node] = {}
        self._running: dict[str, _Running] = {}
        self._progress: dict[str, JobProgress] = {}
        self._board: Any = None
        self._board_ref: Any = None
        self._seen = 0.0
        self._started = False
        self._closed = False
        self.timings: list[Timing] = []
        """One entry per training that returned, in the order seen."""
        self._owned = connect(address)
        self._local = address is None and self._owned is not None
        """This executor started the Ray instance here: its raylet cannot come back."""
        try:
            self._setup(torch_threads, use_gpus, workers_per_gpu, start_wait_s)
        except BaseException:
            self.shutdown()
            raise

    def _setup(self, torch_threads: int, use_gpus: bool, workers_per_gpu: int,
               start_wait_s: float) -> None:
        ray = self._ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        from darlei.execution import ray_probe
        from darlei.execution.ray_remote import ProgressBoard, run_on_node

        self._affinity = NodeAffinitySchedulingStrategy
        ray.cloudpickle.register_pickle_by_value(ray_probe)  # see ray_probe's docstring
        self._head = ray_probe.versions()
        self._probe_fn = ray.remote(num_cpus=0, max_retries=0)(ray_probe.versions)
        self._run_fn = ray.remote(max_retries=0, retry_exceptions=False)(run_on_node)
        here = self._here = ray.get_runtime_context().get_node_id()
        self._board = ray.remote(num_cpus=0, max_restarts=0)(ProgressBoard).options(
            scheduling_strategy=NodeAffinitySchedulingStrategy(here, soft=True)).remote()
        nodes = alive_nodes(ray.nodes())
        self.demand: Demand = plan(nodes, workers=self._cap, torch_threads=torch_threads,
                                   use_gpus=use_gpus, workers_per_gpu=workers_per_gpu)
        """What one training asks of a node, fixed for this executor's life."""
        self._device = "cuda:0" if self.demand.gpus > 0 else None
        self._refresh(force=True)
        end = time.time() + start_wait_s
        while time.time() < end and (self._probing() or self.slots == 0):
            self._collect_probes(min(1.0, max(0.0, end - time.time())))
            self._refresh()
        self._started = True
        if self.slots == 0:
            gpu = f" and {self.demand.gpus:g} GPU" if self.demand.gpus else ""
            raise RunError(f"no node of the Ray cluster can hold one training "
                           f"({self.demand.cpus} CPUs{gpu}) after {start_wait_s:g} s: "
                           f"{describe(n.view for n in self._nodes.values())}")

    # -- the cluster --------------------------------------------------------------------------

    def _probing(self) -> bool:
        return any(n.probe is not None for n in self._nodes.values())

    def _refresh(self, force: bool = False) -> None:
        """Take in joined nodes (probe them) and drop left ones, at most every REFRESH_S."""
        now = time.time()
        if force or now - self._seen >= REFRESH_S:
            self._seen = now
            alive = {v.node_id: v for v in alive_nodes(self._ray.nodes())}
            if self._local and self._here not in alive:
                raise _raylet_died("its node is no longer alive")
            for nid in [nid for nid in self._nodes if nid not in alive]:
                del self._nodes[nid]  # its running tasks fail through Ray, and are retried
            for nid, view in alive.items():
                node = self._nodes.get(nid)
                if node is None:
                    node = self._nodes[nid] = _Node(view)
                    strategy = self._affinity(nid, soft=False)
                    node.probe = self._probe_fn.options(scheduling_strategy=strategy).remote()
                node.view = view
        self._collect_probes(0.0)

    def _collect_probes(self, timeout: float) -> None:
        from darlei.execution.ray_probe import mismatch

        ray = self._ray
        pending = {n.probe: n for n in self._nodes.values() if n.probe is not None}
        if not pending:
            return
        ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=timeout)
        for ref in ready:
            node = pending[ref]
            node.probe = None
            try:
                there = ray.get(ref)
            except (ray.exceptions.NodeDiedError, ray.exceptions.TaskUnschedulableError,
                    ray.exceptions.WorkerCrashedError):
                self._nodes.pop(node.view.node_id, None)  # it left before it answered
                continue
            except ray.exceptions.RayError as e:
                raise RunError(f"Ray node {node.view.name} could not run darlei's version "
                               f"probe: {one_line(e)[:300]}") from None
            problem = mismatch(node.view.name, self._head, there)
            if problem is None:
                node.ready = True
            elif not self._started:  # the nodes of the start: the run does not begin
                raise RunError(problem)
            else:  # a node that joined a running evolution: refused, the run goes on
                node.refused = True
                log.warning("darlei: warning: %s; it is left out of this run", problem)

    def _ready(self) -> list[_Node]:
        return [n for n in self._nodes.values() if n.ready]

    @property
    def slots(self) -> int:
        if self._closed:
            return 0
        self._refresh()
        return total_slots((n.view for n in self._ready()), self.demand, self._cap)

    @property
    def threads_per_worker(self) -> int:
        return self.demand.cpus

    def waiting_for(self) -> str | None:
        if self._closed or self.slots > 0:
            return None
        gpu = f" and {self.demand.gpus:g} GPU" if self.demand.gpus else ""
        alive = [n.view for n in self._nodes.values()]
        return (f"no node of the Ray cluster can hold a training ({self.demand.cpus} CPUs{gpu}): "
                f"{describe(alive)}" + ("" if alive else " (every node has left or died)"))

    def nodes(self) -> dict[str, int]:
        """Slots of each checked node that can hold a training, by worker name."""
        held = {n.view.name: capacity(n.view, self.demand) for n in self._ready()}
        return {name: k for name, k in held.items() if k > 0}

    def _free_by_node(self) -> list[tuple[int, _Node]]:
        return [(capacity(n.view, self.demand) - n.running, n) for n in self._ready()]

    def free_slots(self) -> int:
        self._refresh()
        free = self._free()
        if free == 0 and not self._running:  # a cluster with no slot now: do not let the
            self._idle(1.0)                  # caller's loop spin while nodes join
            self._refresh(force=True)
            free = self._free()
        return free

    def _free(self) -> int:
        free = sum(max(0, f) for f, _ in self._free_by_node())
        return max(0, min(free, self._cap - len(self._running)))

    def _idle(self, seconds: float) -> None:
        if self._probing():
            self._collect_probes(seconds)
        else:
            time.sleep(max(0.0, seconds))

    # -- jobs ---------------------------------------------------------------------------------

    def submit(self, job: Job) -> Handle:
        from darlei.execution.ray_remote import to_wire

        self._refresh()
        choices = [(f, n) for f, n in self._free_by_node() if f > 0]
        if not choices or self._free() == 0:
            raise RunError("no free worker slot")
        _, node = max(choices, key=lambda c: (c[0], c[1].view.node_id))  # spread the load
        token = uuid.uuid4().hex
        wire = to_wire(self._target, job.work, self._device, token)
        options: dict[str, Any] = {
            "num_cpus": self.demand.cpus, "name": f"darlei:{job.agent_id}",
            "scheduling_strategy": self._affinity(node.view.node_id, soft=False),
            "runtime_env": {"env_vars": dict(TASK_ENV)}}
        if self.demand.gpus > 0:
            options["num_gpus"] = self.demand.gpus
        ref = self._run_fn.options(**options).remote(wire, self._board)
        handle = Handle(job, node.view.name, self._device, time.time())
        self._running[job.agent_id] = _Running(handle, ref, node.view.node_id, token)
        node.running += 1
        return handle

    def wait(self, timeout: float) -> list[Outcome]:
        ray = self._ray
        self._refresh()
        self._poll_progress()
        if not self._running:
            self._idle(timeout)
            return []
        limit = timeout
        if self._timeout > 0:
            first_end = min(r.handle.started_mono for r in self._running.values()) + self._timeout
            limit = min(timeout, first_end - time.monotonic())
        by_ref = {r.ref: r for r in self._running.values()}
        refs = list(by_ref)
        ray.wait(refs, num_returns=1, timeout=max(0.0, limit))
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
        outcomes = [self._finish(by_ref[ref]) for ref in ready]
        return outcomes + self._past_timeout()

    def _release(self, run: _Running) -> None:
        self._running.pop(run.handle.job.agent_id, None)
        self._progress.pop(run.token, None)
        node = self._nodes.get(run.node_id)
        if node is not None:
            node.running -= 1

    def _finish(self, run: _Running) -> Outcome:
        ray, exc = self._ray, self._ray.exceptions
        self._release(run)
        h = run.handle
        base: dict[str, Any] = {"agent_id": h.job.agent_id, "worker": h.worker,
                                "started_at": h.started_at}
        try:
            remote = ray.get(run.ref)
        except exc.RayTaskError as e:  # raised outside the guarded job (e.g. an import)
            return Outcome(ok=False, retry=True, error=f"on {h.worker}: {_cause(e)}", **base)
        except (exc.NodeDiedError, exc.TaskUnschedulableError):
            self._nodes.pop(run.node_id, None)  # gone: retries go to the other nodes
            return Outcome(ok=False, retry=True, error=f"Ray node {h.worker} died", **base)
        except exc.WorkerCrashedError:
            return Outcome(ok=False, retry=True,
                           error=f"Ray worker process on {h.worker} died", **base)
        except exc.LocalRayletDiedError:  # this machine's raylet: nothing more can be sent
            raise _raylet_died(f"training {h.job.agent_id} was lost with it") from None
        except exc.RayError as e:  # out of memory, lost objects, runtime env setup...
            oom = isinstance(e, getattr(exc, "OutOfMemoryError", ()))
            return Outcome(ok=False, retry=True, machine_errno=errno.ENOMEM if oom else 0,
                           error=f"{type(e).__name__} on {h.worker}: {one_line(e)[:200]}", **base)
        self.timings.append(Timing(h.job.agent_id, h.worker, h.started_at, remote.started_at,
                                   remote.finished_at, time.time()))
        reply = remote.reply
        if reply.ok:
            return Outcome(ok=True, result=reply.result, artifacts=remote.artifacts, **base)
        return Outcome(ok=False, error=reply.error, retry=reply.retry, detail=reply.detail,
                       machine_errno=reply.machine_errno, **base)

    def _past_timeout(self) -> list[Outcome]:
        if self._timeout <= 0:
            return []
        now, out = time.monotonic(), []
        for run in list(self._running.values()):
            if now - run.handle.started_mono > self._timeout:
                self._kill(run)
                out.append(Outcome(agent_id=run.handle.job.agent_id, worker=run.handle.worker,
                                   ok=False, retry=True, started_at=run.handle.started_at,
                                   error=f"training ran past job_timeout_s={self._timeout:g} s"))
        return out

    def _kill(self, run: _Running) -> None:
        self._release(run)
        with contextlib.suppress(Exception):  # already finished or its node is gone
            self._ray.cancel(run.ref, force=True)

    def cancel(self, agent_id: str) -> bool:
        run = self._running.get(agent_id)
        if run is None:
            return False
        self._kill(run)
        return True

    def progress(self) -> dict[str, JobProgress]:
        return {a: p for a, r in self._running.items() if (p := self._progress.get(r.token))}

    def _poll_progress(self) -> None:
        """Take the board's last answer if it came, and ask again (never blocks)."""
        ray = self._ray
        if self._board is None:
            return
        if self._board_ref is not None:
            ready, _ = ray.wait([self._board_ref], timeout=0)
            if not ready:
                return
            try:
                self._progress = ray.get(self._board_ref)
            except ray.exceptions.RayError:  # progress is a nicety: without it, ETA waits
                self._board = self._board_ref = None
                self._progress = {}
                return
        self._board_ref = self._board.snapshot.remote([r.token for r in self._running.values()])

    def shutdown(self) -> None:
        ray = self._ray
        self._closed = True
        for run in list(self._running.values()):
            self._kill(run)
        if self._board is not None:
            with contextlib.suppress(Exception):
                ray.kill(self._board)
            self._board = self._board_ref = None
        if self._owned is not None:
            self._owned.close()
            self._owned = None


def _raylet_died(detail: str) -> RunError:
    """The raylet of this machine died: the engine cannot submit or hear anything more, so the
    run stops here with the trainings in flight re-queued by the next resume (no retry spent)."""
    return RunError(f"the Ray raylet of this machine died ({detail}): the run stopped; "
                    "resume it with `darlei evolve --resume --executor ray` and its --run-dir "
                    "(a cluster: start Ray on this machine again first)")


def _cause(e: Exception) -> str:
    """The one-line reason of a RayTaskError: its cause's type and message."""
    cause = getattr(e, "cause", None)
    if isinstance(cause, BaseException):
        return f"{type(cause).__name__}: {one_line(cause)[:300]}"
    return one_line(e)[:300]


def ray_executor(config: cfg.RunConfig, *, address: str | None = None,
                 target: str = TRAIN_JOB) -> RayExecutor:
    """The Ray executor for a run's config (the `make_executor` of `evolve`).

    evolution.workers caps the slots, as it sets the processes of the local executor; GPUs are
    used unless train.device is 'cpu'; evolution.gpus (this machine's GPU indices) does not
    apply: Ray assigns the GPUs of its nodes.
    """
    ev = config.evolution
    return RayExecutor(address=address, workers=ev.workers,
                       torch_threads=config.train.torch_threads,
                       use_gpus=config.train.device != "cpu",
                       workers_per_gpu=ev.workers_per_gpu, job_timeout_s=ev.job_timeout_s,
                       target=target)

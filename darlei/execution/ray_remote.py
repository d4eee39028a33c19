"""What a Ray node runs for one job, and the small actor its progress reports go through.

No shared filesystem: the head sends a job with no path of its run directory (`to_wire`), the
node trains into a temporary folder of its own, reads back every file the training wrote and
returns them as bytes with the result (`RemoteReply`); the engine on the head writes them into
the agent's folder. This module imports neither Ray nor torch at the top: a node loads torch
when the first job needs it, after OMP_WAIT_POLICY is set.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from darlei.execution.worker import JobProgress, Reply, load_target, run_guarded

TMP_PREFIX = "darlei-ray-"
"""Prefix of a job's temporary folder on its node (under the node's TMPDIR)."""


@dataclass(frozen=True)
class Wire:
    """What travels to the node for one job."""

    target: str
    """The job function, 'module:function' (see `darlei.execution.worker.load_target`)."""
    work: Any
    """Its argument, with no `out_dir` (see `to_wire`)."""
    device: str | None
    """Torch device ('cuda:0' on a GPU share: Ray sets CUDA_VISIBLE_DEVICES), or None."""
    collect: bool
    """The job asked for files: train into a temporary folder and return what it wrote."""
    token: str
    """Names this attempt in progress reports (a retry gets a new one)."""


@dataclass(frozen=True)
class RemoteReply:
    """How the job ended on its node."""

    reply: Reply
    """As from a local worker: a result, or a final or retriable error."""
    artifacts: dict[str, bytes] = field(default_factory=dict)
    """Every file the job wrote, by path relative to its folder (posix separators)."""
    started_at: float = 0.0
    """Unix time (node clock) the job function was called."""
    finished_at: float = 0.0
    """Unix time (node clock) its files were read back."""
    pid: int = 0
    """The Ray worker process that ran it."""


def to_wire(target: str, work: Any, device: str | None, token: str) -> Wire:
    """The job for a node: a dataclass `work` with an `out_dir` (a TrainJob) loses that path
    (it names a folder of the head) and is marked to collect its files instead."""
    collect = False
    if dataclasses.is_dataclass(work) and not isinstance(work, type) \
            and any(f.name == "out_dir" for f in dataclasses.fields(work)):
        collect = getattr(work, "out_dir", None) is not None
        work = dataclasses.replace(work, out_dir=None)
    return Wire(target, work, device, collect, token)


def read_tree(root: Path) -> dict[str, bytes]:
    """Every file under `root` as bytes, by posix path relative to it."""
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def run_on_node(wire: Wire, board: Any = None) -> RemoteReply:
    """Run one job here (a Ray task's body); progress goes to the `board` actor, if any."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    last = [0.0]

    def report(env_steps: int, total: int, sps: float) -> None:
        now = time.time()
        if board is None or (now - last[0] < 1.0 and env_steps < total):
            return  # at most one message a second, as from a local worker
        last[0] = now
        board.report.remote(wire.token, JobProgress(int(env_steps), int(total), float(sps), now))

    fn = load_target(wire.target)
    started = time.time()
    if not wire.collect:
        reply = run_guarded(fn, wire.work, wire.device, report)
        return RemoteReply(reply, {}, started, time.time(), os.getpid())
    tmp = Path(tempfile.mkdtemp(prefix=TMP_PREFIX))
    try:
        work = dataclasses.replace(wire.work, out_dir=str(tmp))
        reply = run_guarded(fn, work, wire.device, report)
        files = read_tree(tmp) if reply.ok else {}
        return RemoteReply(reply, files, started, time.time(), os.getpid())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class ProgressBoard:
    """The last progress report of each running attempt (a Ray actor on the head's node)."""

    def __init__(self) -> None:
        self.latest: dict[str, JobProgress] = {}

    def report(self, token: str, progress: JobProgress) -> None:
        self.latest[token] = progress

    def snapshot(self, tokens: list[str]) -> dict[str, JobProgress]:
        """The reports of `tokens`; every other attempt's report is forgotten."""
        keep = set(tokens)
        self.latest = {t: p for t, p in self.latest.items() if t in keep}
        return dict(self.latest)

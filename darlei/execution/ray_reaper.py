"""A watchdog that ends the local Ray instance's processes when the engine that started it dies.

`ray.init()` without an address starts a Ray instance whose GCS and raylet share the engine's
fate, but the raylet's own children (the dashboard and runtime-env agents) outlive a SIGKILL-ed
engine, re-parented to init, and keep running. So before it starts the instance, the engine
marks its environment (`DARLEI_RAY_OWNER`, inherited by the GCS, the raylet and the workers)
and starts this watchdog in a session of its own. It notes the instance's raylet every 2 s
and waits for the end of a pipe that only the engine holds; then it SIGKILLs every process
that carries the mark or names that raylet as its parent (`RAY_RAYLET_PID`, which the agents
carry instead of the mark). A normal shutdown closes the pipe too, after `ray.shutdown()`, so
leftovers are ended either way.
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid

MARK = "DARLEI_RAY_OWNER"
"""Environment variable that tags the processes of one local Ray instance."""

WATCH = r"""
import os, select, signal, sys
mark, me, engine = sys.argv[1].encode(), os.getpid(), int(sys.argv[2])

def processes():
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if int(pid) not in (me, engine):
            try:
                with open(f"/proc/{pid}/environ", "rb") as f:
                    env = set(f.read().split(b"\0"))
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    yield int(pid), env, f.read()
            except OSError:
                pass  # gone already, or not ours to read

raylets = set()  # the raylet's agents do not carry the mark but name their raylet
while True:
    ready, _, _ = select.select([0], [], [], 2.0)
    if ready and not os.read(0, 4096):
        break  # the engine closed its end or died
    raylets |= {pid for pid, env, cmd in processes() if mark in env and b"raylet" in cmd}
tags = {mark} | {b"RAY_RAYLET_PID=%d" % pid for pid in raylets}
for pid, env, _ in processes():
    if tags & env:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
"""


class Reaper:
    """The watchdog of one local Ray instance; `release()` when Ray was shut down."""

    def __init__(self) -> None:
        self.mark = f"{os.getpid()}-{uuid.uuid4().hex}"
        os.environ[MARK] = self.mark  # before ray.init: every Ray process inherits it
        env = {k: v for k, v in os.environ.items() if k != MARK}
        self._proc: subprocess.Popen | None = None
        if not os.path.isdir("/proc"):
            return  # not Linux: no /proc to find the processes by (Ray's own cleanup only)
        self._proc = subprocess.Popen(
            [sys.executable, "-c", WATCH, f"{MARK}={self.mark}", str(os.getpid())],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env=env, start_new_session=True)

    def release(self) -> None:
        """Ray is shut down: end what is left of it now, and the watchdog."""
        if os.environ.get(MARK) == self.mark:
            del os.environ[MARK]
        if self._proc is not None and self._proc.stdin is not None:
            self._proc.stdin.close()
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
            self._proc = None

"""The layout of a run directory, and the lock that keeps a second engine out of it.

```
run_dir/
  population.sqlite        the store (WAL: -wal and -shm files beside it)
  engine.lock              the running engine's pid (the lock is on run_dir itself)
  config.yaml              the run's config, for reading by eye (the store holds the real one)
  agents/<id>/genome.json  the genome as stored
              model.xml    its MJCF (written by the worker that trains it)
              checkpoint.pt, curve.json, result.json, tb/   written by the trainer
```

Upstream DARLEI used this directory as its database (file counts and modification times); here
files are artifacts only: what an agent is and where it stands lives in the store.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from types import TracebackType

from darlei.errors import RunError

TRAINING_ARTIFACTS = ("checkpoint.pt", "curve.json", "result.json", "model.xml")
"""Files a training writes; removed before a retry so nothing of a lost attempt survives."""
CRASH_LOG = "crash.log"
"""In an agent's folder: the tracebacks of its crashed training attempts, appended by the engine."""


class RunLayout:
    """Paths inside a run directory."""

    def __init__(self, run_dir: Path | str) -> None:
        self.run_dir = Path(run_dir)
        self.db = self.run_dir / "population.sqlite"
        self.lock = self.run_dir / "engine.lock"
        self.config = self.run_dir / "config.yaml"
        self.agents = self.run_dir / "agents"

    def make(self) -> Path:
        """Create the run directory (and its parents); RunError when the path, or a folder on
        it, is an existing file: mkdir would raise FileExistsError or NotADirectoryError."""
        for path in (self.run_dir, *self.run_dir.parents):
            if path.exists() and not path.is_dir():
                what = "the run directory" if path == self.run_dir else f"{path}, on the path,"
                raise RunError(f"cannot make the run directory {self.run_dir}: {what} is an "
                               "existing file, not a directory (choose another --run-dir)")
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError, PermissionError) as e:
            raise RunError(f"cannot make the run directory {self.run_dir}: "
                           f"{e.strerror or e}") from None
        return self.run_dir

    def agent_dir(self, id: str) -> Path:
        """run_dir/agents/<id>: the agent's genome, MJCF, checkpoint, curve and TensorBoard logs."""
        if not id or "/" in id or id in (".", ".."):
            raise RunError(f"agent id {id!r} cannot name a directory")
        return self.agents / id

    def stored_path(self, path: str, id: str) -> str:
        """A file of agent `id` as the store keeps it: relative to the run directory
        (`agents/<id>/checkpoint.pt`) whatever directory the writer ran in, so the run can be
        moved and read from anywhere; a path outside the run stays absolute."""
        tail = _agent_tail(Path(path), id)
        if tail is not None:
            return tail.as_posix()
        absolute = Path(os.path.abspath(path))
        try:
            return absolute.relative_to(Path(os.path.abspath(self.run_dir))).as_posix()
        except ValueError:
            return str(absolute)

    def read_path(self, stored: str, id: str) -> str:
        """The absolute path of a file the store names: relative to the run directory, or, in
        a store written before darlei kept them so, relative to the working directory of its
        engine (`runs/r/agents/<id>/checkpoint.pt`: found by its `agents/<id>` part)."""
        path = Path(stored)
        if path.is_absolute():
            return stored
        return os.path.abspath(self.run_dir / (_agent_tail(path, id) or path))

    def genome_file(self, id: str) -> Path:
        return self.agent_dir(id) / "genome.json"

    def model_file(self, id: str) -> Path:
        return self.agent_dir(id) / "model.xml"


def _agent_tail(path: Path, agent_id: str) -> Path | None:
    """The part of `path` from its last `agents/<agent_id>` on, or None."""
    parts = path.parts
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "agents" and parts[i + 1] == agent_id:
            return Path(*parts[i:])
    return None


class EngineLock:
    """An exclusive flock on the run directory itself for the engine's lifetime.

    The lock is taken on a descriptor of the directory, which cannot be removed while it holds a
    run, so no `rm engine.lock` lets a second engine in beside a running one (a lock on a file
    inside it could be unlinked, and the next engine locked a new file of the same name).
    SQLite's own locks on the store are POSIX fcntl locks, independent of flock on Linux, so
    the two never interfere. `engine.lock` is still written, with the engine's pid, for a reader
    (and flock-ed too, so an older darlei on the same run sees the engine). The kernel drops
    the locks when the process dies, SIGKILL included, so a killed engine never leaves a stale
    one. The descriptors are not inherited by worker processes (Python opens files
    non-inheritable), so workers cannot keep them alive.
    """

    def __init__(self, layout: RunLayout, command: str | None = None) -> None:
        self.layout = layout
        self.path = layout.lock
        self.command = command
        """What holds the lock ('darlei evolve', 'darlei noise', ...), written into the file
        beside the pid so that `darlei status` can say which command is running."""
        self._fds: list[int] = []

    def acquire(self) -> None:
        self.layout.make()
        try:
            self._lock(os.open(self.layout.run_dir, os.O_RDONLY | os.O_DIRECTORY))
            self._lock(os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644))
            os.ftruncate(self._fds[-1], 0)
            os.write(self._fds[-1],
                     f"{os.getpid()} {self.command or ''}".rstrip().encode() + b"\n")
        except BaseException:  # a full disk at the pid: the locks are not kept either
            self.release()
            raise

    def _lock(self, fd: int) -> None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunError(f"another engine is running on {self.layout.run_dir}: "
                           f"{self.holder() or 'a darlei command'} holds its lock") from None
        self._fds.append(fd)

    def held(self) -> bool:
        """Whether some engine holds the lock now (probed without blocking or creating it)."""
        for path, flags in ((self.layout.run_dir, os.O_RDONLY | os.O_DIRECTORY),
                            (self.path, os.O_RDONLY)):
            try:
                fd = os.open(path, flags)
            except OSError:  # no run directory, or no engine.lock: nothing holds that one
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            finally:
                os.close(fd)  # closing drops the probe's own shared lock
        return False

    def holder(self) -> str | None:
        """Which command holds the lock now ('darlei noise (pid 4242)'); None when none does.
        A lock file of before the command was written names 'a darlei command'."""
        if not self.held():
            return None
        try:
            pid, _, command = self.path.read_text(errors="replace").strip().partition(" ")
        except OSError:
            return "a darlei command"
        name = " ".join(command.split())[:60] or "a darlei command"
        return f"{name} (pid {pid})" if pid.isdigit() else name

    def release(self) -> None:
        while self._fds:
            fd = self._fds.pop()
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __enter__(self) -> EngineLock:
        self.acquire()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()

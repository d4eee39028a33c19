"""One check, before anything is written, of every path a command will write.

A command names its outputs (`Output(path, "dir" | "file", option)`) and calls `check_outputs`
first: each path exists or can be made (nothing on its way is a file), is a directory where a
directory is needed or a file where a file is, and lies where this user may write. A failure is
one ConfigError naming the option and the path, instead of a traceback part way through a run.
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from darlei.errors import ConfigError


@dataclass(frozen=True)
class Output:
    """A path a command writes: `kind` "dir" (a folder it fills) or "file" (one file)."""

    path: Path
    kind: Literal["dir", "file"]
    option: str
    """How the user named it (`--out`, `RUN_DIR`), for the message."""


def _loop(path: Path) -> bool:
    """Whether `path` is a loop of symbolic links (or lies under one): `exists()` says no."""
    try:
        os.stat(path)
    except OSError as e:
        return e.errno == errno.ELOOP
    return False


def _nearest_existing(path: Path) -> Path:
    """The path itself or its closest ancestor that exists (the working directory at worst)."""
    probe = path
    while not probe.exists() and not probe.is_symlink():
        if probe.parent == probe:
            break
        probe = probe.parent
    return probe


def _writable(folder: Path) -> bool:
    """Whether this process may create entries in `folder` (mode bits, ACLs, read-only mounts:
    the kernel's answer, so root passes where its capabilities let it)."""
    return os.access(folder, os.W_OK | os.X_OK)


def problem(out: Output) -> str | None:
    """What stops `out` from being written, in a phrase, or None."""
    path = Path(out.path)
    where = f"{out.option} {path}"
    loop = next((p for p in (*reversed(path.parents), path) if p.is_symlink() and _loop(p)), None)
    if loop is not None:
        return (f"{where} is a loop of symbolic links" if loop == path else
                f"{where} lies under {loop}, a loop of symbolic links")
    if path.exists():
        if out.kind == "dir" and not path.is_dir():
            return f"{where} is a file, not a directory"
        if out.kind == "file" and path.is_dir():
            return f"{where} is a directory, not a file"
        folder = path if out.kind == "dir" else path.parent
        if not _writable(folder):
            return f"{where}: permission denied writing in {folder} (not writable by this user)"
        if out.kind == "file" and not os.access(path, os.W_OK):
            return f"{where} is not writable by this user"
        return None
    if path.is_symlink():
        return f"{where} is a broken symbolic link"
    found = _nearest_existing(path.parent if path.parent != path else path)
    if not found.is_dir():
        return f"{where} lies under {found}, which is a file, not a directory"
    if not _writable(found):
        return (f"{where} cannot be created: permission denied writing in {found} (not "
                "writable by this user)")
    return None


def check_outputs(*outputs: Output | None) -> None:
    """ConfigError for the first output that cannot be written; None entries are skipped."""
    for out in outputs:
        if out is None:
            continue
        found = problem(out)
        if found is not None:
            raise ConfigError(found)


def check_run_dir(run_dir: Path, option: str = "RUN_DIR") -> None:
    """A run directory a command adds rows or files to: the folder and its store writable (a
    missing one is left to the command, which says it is not a run)."""
    if not Path(run_dir).exists():
        return
    check_outputs(Output(run_dir, "dir", option))
    for name in ("population.sqlite", "population.sqlite-wal", "population.sqlite-shm"):
        if (Path(run_dir) / name).exists():
            check_outputs(Output(Path(run_dir) / name, "file", option))

"""The exceptions darlei raises for problems a user can fix.

The CLI turns every `DarleiError` into a one-line message and a non-zero exit (75 for a
`ResourceError`, 2 for the others); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import os
import reprlib
from typing import Any


def one_line(error: BaseException | str, default: str = "unknown error") -> str:
    """An error's message on one line: MuJoCo's parser and compiler messages span several."""
    return " ".join(str(error).split()) or default


def shown(value: Any, limit: int = 80) -> str:
    """A value's repr for a message, capped: a user's value may be megabytes of YAML, and the
    message stays one short line (reprlib never walks past what it shows)."""
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 3, 8, 8, 8, 8
    r.maxstring = r.maxother = r.maxlong = limit
    text = r.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def not_utf8(text: str | os.PathLike[str]) -> str | None:
    """`text` as its bytes read (`runs/bad\\xff\\xfename`) when it holds bytes that are not
    UTF-8 (a name Python took from the system with surrogate escapes); None when it is UTF-8.
    darlei writes its paths into UTF-8 text (TensorBoard logs, configs, reports), where such a
    name cannot go."""
    text = os.fspath(text)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return os.fsencode(text).decode("utf-8", "backslashreplace")
    return None


def utf8_refusal(shown: str, what: str) -> str:
    """The one line that refuses a name `not_utf8` showed as `shown`."""
    return (f"{what} {shown} is not valid UTF-8: darlei writes its paths into UTF-8 files "
            "(TensorBoard logs, configs, reports); give it a UTF-8 name")


class DarleiError(Exception):
    """A problem with the user's input, files or settings, explained in one line."""


class ConfigError(DarleiError):
    """A config file, preset name or override that does not fit the typed config."""


class GenomeError(DarleiError):
    """A genome that is malformed or violates the UNIMAL rules."""


class ModelError(DarleiError):
    """An MJCF model that does not compile or does not fit the task (no free root, no motors)."""


class SimulationError(DarleiError):
    """A simulation that went unstable beyond what the task can absorb by resetting."""


class EnvError(DarleiError):
    """A gymnasium env used out of turn: after `close()`, or an ended env stepped without the
    reset its autoreset mode asks for."""


class CheckpointError(DarleiError):
    """A checkpoint file that is truncated, foreign or from an incompatible version."""


class RunError(DarleiError):
    """A run directory that is missing, locked by another engine, or inconsistent."""


class ResourceError(DarleiError, OSError):
    """The machine ran out of something (memory, threads, file descriptors, disk space): a fault
    of neither the input nor a body (`darlei/faults.py` tells them apart). An OSError with the
    errno of what ran out; the CLI exits 75 with what to free."""

    def __init__(self, code: int, message: str) -> None:
        OSError.__init__(self, code, message)
        self.message = message

    def __str__(self) -> str:
        return self.message

    def __reduce__(self) -> tuple[type, tuple[int, str]]:
        return (type(self), (self.errno, self.message))

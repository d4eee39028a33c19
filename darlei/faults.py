"""Faults of the machine, told apart from faults of a body.

A training can fail because of its body (a model that does not compile, a simulation that blows
up: final, the agent is failed) or because the machine ran out of something: memory (Python's
MemoryError, MuJoCo's "Could not allocate memory", torch's allocator, a shared library that
cannot be mapped under `ulimit -v`), threads, file descriptors or disk space. Those say nothing
about the body: its agent goes back to the queue, and a command the machine keeps failing
stops with one line and exit 75. This module names the fault an error is, from its type, its
errno or its words (MuJoCo and libraries wrap allocation failures in their own errors, and a
worker that dies of one leaves only its last words on stderr).
"""

from __future__ import annotations

import errno
import functools
import os
import resource
from collections.abc import Callable
from typing import Any, TypeVar

from darlei.errors import ResourceError, one_line

FULL_DISK = (errno.ENOSPC, errno.EDQUOT)
"""A full disk or quota: the command stops at once, waiting mends nothing."""
TRANSIENT = (errno.ENOMEM, errno.EAGAIN, errno.EMFILE, errno.ENFILE)
"""Memory, threads and descriptors: the job is tried again after a pause."""
MACHINE = (*FULL_DISK, *TRANSIENT)

_WORDS: tuple[tuple[str, int], ...] = (
    ("could not allocate memory", errno.ENOMEM),  # MuJoCo
    ("can't allocate memory", errno.ENOMEM),  # torch's CPU allocator
    ("cannot allocate memory", errno.ENOMEM),  # strerror(ENOMEM), glibc's loader
    ("out of memory", errno.ENOMEM),  # CUDA, MuJoCo's arena
    ("failed to map segment", errno.ENOMEM),  # dlopen of libtorch under ulimit -v
    ("bad_alloc", errno.ENOMEM),  # C++ (`terminate called after ... std::bad_alloc`)
    ("memoryerror", errno.ENOMEM),  # a Python traceback's last line
    ("can't start new thread", errno.EAGAIN),  # Python's threading
    ("thread creation failed", errno.EAGAIN),  # libgomp, the OpenMP of torch
    ("thread constructor failed", errno.EAGAIN),  # MuJoCo's thread pool
    ("too many open files", errno.EMFILE),
    ("no space left on device", errno.ENOSPC),
)


def words_errno(text: str) -> int:
    """The machine fault that a message or a dead process's last words name; 0 if none."""
    low = text.lower()
    return next((code for words, code in _WORDS if words in low), 0)


def machine_errno(error: BaseException | None) -> int:
    """The errno of the machine fault that `error` is or was caused by (ENOMEM, EAGAIN for a
    thread that cannot start, EMFILE or ENFILE, ENOSPC or EDQUOT); 0 for anything else (a
    body's fault, bad input, a bug)."""
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, ResourceError) and error.errno in MACHINE:
            return error.errno  # already told apart (EAGAIN included: a thread could not start)
        if isinstance(error, MemoryError):
            return errno.ENOMEM
        if isinstance(error, OSError) and error.errno is not None:
            if error.errno in MACHINE and error.errno != errno.EAGAIN:
                return error.errno
            if error.errno != errno.EAGAIN:  # EAGAIN alone is a busy resource, not the machine
                found = words_errno(str(error))
                if found:
                    return found
        elif not isinstance(error, (KeyboardInterrupt, SystemExit)):
            found = words_errno(str(error))
            if found:
                return found
        error = error.__cause__ or error.__context__
    return 0


def what(code: int) -> str:
    """What ran out, in a phrase."""
    if code == errno.ENOMEM:
        return "out of memory"
    if code == errno.EAGAIN:
        return "no thread could start"
    if code in (errno.EMFILE, errno.ENFILE):
        return "too many open files"
    if code in FULL_DISK:
        return "no space left on the disk"
    return os.strerror(code).lower()


def described(code: int, error: str) -> str:
    """`error` (a fault's one line) beginning with what ran out."""
    return error if error.startswith(what(code)) else f"{what(code)} ({error})"


def _limits(*which: tuple[int, int, str, str]) -> str:
    """' (`ulimit -v`, now 900000 KiB)' for the limits in force among (limit, unit, flag,
    unit name); '' where none is."""
    shown = []
    for limit, unit, flag, name in which:
        soft, _ = resource.getrlimit(limit)
        if soft != resource.RLIM_INFINITY:
            shown.append(f"`ulimit -{flag}`, now {soft // unit}{name}")
    return f" ({'; '.join(shown)})" if shown else ""


_AS = (resource.RLIMIT_AS, 1024, "v", " KiB")


def advice(code: int) -> str:
    """What frees it, in a phrase ("free memory ..."), with the limits in force where any are."""
    if code == errno.ENOMEM:
        return ("free memory or raise the address-space limit" + _limits(_AS)
                + ", or lower evolution.workers or task.num_envs")
    if code == errno.EAGAIN:
        return ("free memory or raise the limits on address space and processes"
                + _limits(_AS, (resource.RLIMIT_NPROC, 1, "u", "")))
    if code in (errno.EMFILE, errno.ENFILE):
        return ("raise the limit of open files" + _limits((resource.RLIMIT_NOFILE, 1, "n", ""))
                + ", e.g. `ulimit -n 4096`")
    return "free space"


def resource_error(error: BaseException, where: str = "") -> ResourceError | None:
    """The ResourceError that `error` is a machine fault of (`where`: what it was doing), or
    None when it is not one."""
    code = machine_errno(error)
    if not code:
        return None
    detail = one_line(error, "")[:200]
    said = f"{type(error).__name__}: {detail}" if detail else type(error).__name__
    at = f", {where}" if where else ""
    return ResourceError(code, f"{what(code)} ({said}{at})")


def reraise_machine(error: BaseException, where: str = "") -> None:
    """Raise the ResourceError of `error` if it is a machine fault (at the places that wrap a
    library's errors into a body's: a model that 'does not compile' for want of memory is not
    the model's fault); return otherwise."""
    found = resource_error(error, where)
    if found is not None:
        raise found from None


F = TypeVar("F", bound=Callable[..., Any])


def resource_errors(fn: F) -> F:
    """`fn` with a fault of the machine leaving it as a ResourceError (the API's one error for
    it: an OSError too, with its errno), whatever library raised it."""

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ResourceError:
            raise
        except Exception as e:
            found = resource_error(e)
            if found is None:
                raise
            raise found from e

    return wrapped  # type: ignore[return-value]

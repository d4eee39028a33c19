"""torch's intra-op thread count, set for a block and restored after (it is per process); and
what a background thread's full disk prints."""

from __future__ import annotations

import contextlib
import errno
import os
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Use `n` torch threads inside the block (0: one per core), then restore the caller's.

    Set OMP_WAIT_POLICY=PASSIVE before Python starts so that idle OpenMP threads do not spin
    against the simulator's (docs/training.md).
    """
    import torch

    before = torch.get_num_threads()
    want = n if n > 0 else max(1, os.cpu_count() or 1)
    if want == before:
        yield
        return
    torch.set_num_threads(want)
    try:
        yield
    finally:
        torch.set_num_threads(before)


_FULL = (errno.ENOSPC, errno.EDQUOT)


def quiet_full_disk_in_threads() -> None:
    """A background thread that dies of a full disk (TensorBoard's event writer) prints no
    traceback: the thread that owns it meets the same error at its next write and stops the
    command with the one-line exit-75 message, which the traceback would precede. Other errors
    of threads print as before. Called once per process, by the CLI and each worker."""
    default = threading.excepthook
    if getattr(default, "darlei_quiet", False):
        return

    def hook(args: threading.ExceptHookArgs) -> None:
        if isinstance(args.exc_value, OSError) and args.exc_value.errno in _FULL:
            return
        default(args)

    hook.darlei_quiet = True  # type: ignore[attr-defined]
    threading.excepthook = hook

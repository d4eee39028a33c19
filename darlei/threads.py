"""torch's intra-op thread count, set for a block and restored after (it is per process)."""

from __future__ import annotations

import contextlib
import os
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

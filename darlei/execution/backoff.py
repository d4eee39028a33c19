"""What a command does when the machine fails a training: the job goes back to the queue, new
jobs wait a pause that doubles, and a machine that keeps failing stops the command.

A fault of the machine (`darlei.faults`: memory, threads, descriptors) says nothing about the
body: its agent is retried without spending a retry, after a pause in which other programs may
give the memory back. When `strikes` of them come in a row with no training finished between,
waiting is not mending it (`ulimit -v` too low, a machine too small for the run): the command
stops with a ResourceError (one line and exit 75 at the CLI), its store consistent, and a
resume goes on where it stopped. A full disk stops it at once: nothing frees space but a person.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from darlei.errors import ResourceError
from darlei.faults import FULL_DISK, described

STRIKES = 3
"""Machine faults in a row, with no training finished between, that stop a command."""
PAUSE_S = 2.0
"""The pause after the first of them; it doubles with each one more."""


@dataclass
class MachineFaults:
    """The machine faults of one command in a row, and the pause they impose on new jobs."""

    strikes: int = STRIKES
    pause_s: float = PAUSE_S
    count: int = 0
    until: float = 0.0
    """time.monotonic() at which new jobs may start again."""

    def fault(self, code: int, error: str, label: str) -> str:
        """Count the fault `code` (an errno of `darlei.faults.MACHINE`) of the training
        `label`; its note for the event line ("retried in 4 s"), or ResourceError when the
        command must stop."""
        self.count += 1
        error = described(code, error)
        if code in FULL_DISK or self.count >= self.strikes:
            times = f", {self.count} times in a row" if self.count > 1 else ""
            raise ResourceError(code, f"{error} (training {label}{times})")
        pause = self.pause_s * 2 ** (self.count - 1)
        self.until = time.monotonic() + pause
        return f"{label} back to the queue, the machine's fault: {error}; retried in {pause:g} s"

    def success(self) -> None:
        """A training finished: the machine can hold one, the count starts again."""
        self.count = 0

    def wait_s(self) -> float:
        """Seconds before new jobs may start (0: now)."""
        return max(0.0, self.until - time.monotonic())

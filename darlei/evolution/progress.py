"""Plain progress lines of an evolution: what `darlei.evolve` prints by default, and what
`darlei evolve` prints into a log file (its live bar shows the rest on a terminal)."""

from __future__ import annotations

import sys
from collections.abc import Callable

from darlei.evolution.engine import Snapshot
from darlei.formatting import number


def best_of(s: Snapshot) -> str:
    """'best 1.234 (c00012)', or 'best -' before any agent finished."""
    return f"best {number(s.best_fitness)} ({s.best_id})" if s.best_id else "best -"


class ProgressLines:
    """An `on_progress` that writes one line per event (an agent finished, failed or retried,
    a child made; not a training's start) and, every `every_s` seconds, where the run stands
    (the first as soon as the throughput is measured; None: never)."""

    def __init__(self, write: Callable[[str], None] | None = None,
                 every_s: float | None = 60.0) -> None:
        self.write = write or (lambda line: print(line, file=sys.stderr, flush=True))
        self.every_s = every_s
        self._event = ""
        self._line = 0.0

    def __call__(self, s: Snapshot) -> None:
        if s.event and s.event != self._event and " started on " not in s.event:
            self.write(f"  {s.event}")
        self._event = s.event
        if self.every_s is None:
            return
        first = not self._line and s.steps_per_s is not None
        if first or s.elapsed_s - self._line >= self.every_s:
            self._line = max(s.elapsed_s, 1e-9)
            self.write(f"  progress: {s.progress_line()}; {best_of(s)}")

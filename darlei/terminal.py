"""Rich consoles for the commands' live lines and tables.

On a terminal they follow its width. Written to a file or a pipe (a log), rich would wrap every
line at 80 columns; there a line is kept whole instead, so a log has one line per message and
`grep` finds it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console

LOG_WIDTH = 4096
"""Columns of a console that is not a terminal: wide enough that no line is cut."""


def console(*, stderr: bool = False) -> Console:
    """A console on stdout (results) or stderr (progress, messages)."""
    from rich.console import Console

    out = Console(stderr=stderr)
    if out.is_terminal:
        return out
    return Console(stderr=stderr, width=LOG_WIDTH, soft_wrap=True)

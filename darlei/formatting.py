"""How numbers are shown in tables, summaries and pages: one rule for every command."""

from __future__ import annotations

import math

MISSING = "-"
"""What a missing or non-finite value is shown as."""


def number(x: float | int | None, digits: int = 3, missing: str = MISSING) -> str:
    """`x` with `digits` decimals; `missing` for None, NaN and infinities. A value that rounds
    to zero is "0.000", never "-0.000" (a creature standing still drifts by micrometres)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return missing
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


def duration(seconds: float | None) -> str:
    """A duration as '45 s', '12.5 min', '3.2 h' or '2.1 days'."""
    if seconds is None or not math.isfinite(seconds):
        return MISSING
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"

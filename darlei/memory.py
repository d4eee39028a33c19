"""What the machine can give an allocation, and sizes written for people (shared by the checks
that refuse a size before allocating it)."""

from __future__ import annotations

import os


def available_memory() -> int | None:
    """Bytes the machine can give a new allocation now: MemAvailable, else physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def size_text(n: float) -> str:
    """1.2e12 -> '1.2 TB', 3.4e9 -> '3.4 GB', 5e6 -> '5.0 MB' (decimal units)."""
    for unit, scale in (("PB", 1e15), ("TB", 1e12), ("GB", 1e9)):
        if n >= scale / 10 and (unit == "GB" or n >= scale):
            return f"{n / scale:,.1f} {unit}"
    return f"{n / 1e6:.1f} MB"

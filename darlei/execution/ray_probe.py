"""The version probe each Ray node runs before its first training.

The executor sends `versions` to a node by value (Ray's cloudpickle registers this module so),
not by reference: a node with another darlei, or none, cannot import this module as the head
has it, yet must still answer with what it has. So this module imports nothing of darlei.
"""

from __future__ import annotations

import importlib

PACKAGES = ("darlei", "mujoco")
"""What must match the head: our code and the simulator (a model compiles and steps alike)."""


def versions() -> dict[str, str]:
    """The version of each package in PACKAGES as this process imports it."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = str(importlib.import_module(name).__version__)
        except Exception as e:  # a node without the package answers, not crashes
            out[name] = f"none ({type(e).__name__})"
    return out


def mismatch(node: str, head: dict[str, str], there: dict[str, str]) -> str | None:
    """One line naming `node` and both versions where `there` differs from `head`, or None."""
    if all(head.get(p) == there.get(p) for p in PACKAGES):
        return None

    def show(v: dict[str, str]) -> str:
        return f"darlei {v.get('darlei', '?')} with MuJoCo {v.get('mujoco', '?')}"

    return (f"Ray node {node} runs {show(there)}, the head {show(head)}: install the head's "
            "versions on every node before it joins (no training was started there)")

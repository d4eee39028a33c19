"""The stored form of the behaviour descriptor (darlei/rl/behaviour.py measures it): JSON text.

The store and the selection strategies read descriptors without importing torch.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

MAX_FEET = 10
"""Foot slots of the descriptor: a creature has at most 10 limbs, so at most 10 feet."""
DESCRIPTOR_SIZE = MAX_FEET + 1
"""Contact frequencies of MAX_FEET feet, then the torso displacement per episode."""


def descriptor_json(descriptor: Sequence[float]) -> str | None:
    """The descriptor as JSON text for the store (None if it has no finite displacement)."""
    if len(descriptor) != DESCRIPTOR_SIZE or not all(math.isfinite(x) for x in descriptor):
        return None
    return json.dumps([round(float(x), 6) for x in descriptor])


def parse_descriptor(text: str | None) -> tuple[float, ...] | None:
    """A stored descriptor back as numbers (None: missing or not a DESCRIPTOR_SIZE list)."""
    if not text:
        return None
    try:
        values = json.loads(text)
    except (ValueError, TypeError):
        return None
    if not isinstance(values, list) or len(values) != DESCRIPTOR_SIZE:
        return None
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        return None
    return out if all(math.isfinite(x) for x in out) else None

"""Field-by-field comparison of two configs, for the rule that a resumed run keeps its config.

`darlei evolve --resume` builds a config from its command line and accepts it when every field
equals the stored run's, execution fields (where and how the run executes) aside; the first
field that differs is named with both values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Iterator
from typing import Any

import yaml

from darlei.config.overrides import plain


def leaves(config: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted path, value) of every non-section field of `config`, in schema order."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            yield from leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value


def first_difference(stored: Any, given: Any, ignore: Collection[str] = ()
                     ) -> tuple[str, Any, Any] | None:
    """(path, stored value, given value) of the first field that differs, skipping `ignore`.

    Both configs must be of one type; values compare with == (so 2 and 2.0 are equal).
    """
    for (path, a), (_, b) in zip(leaves(stored), leaves(given), strict=True):
        if path not in ignore and a != b:
            return path, a, b
    return None


def show(value: Any) -> str:
    """A value as one would type it after `--set k=`: YAML flow style (true, [0, 1], cpu)."""
    text = yaml.safe_dump(plain(value), default_flow_style=True, width=1 << 16).strip()
    return text.removesuffix("...").strip()

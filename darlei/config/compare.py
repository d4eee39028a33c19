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
    """(dotted path, value) of every non-section field of `config`, in schema order (an
    extension's knobs under its name, `task.variable.terrain_length`)."""
    from darlei.config.schema import EXTENSIONS

    ext = EXTENSIONS.get(type(config))
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if ext is not None and f.name == ext.options_field:
            if value is not None:
                yield from leaves(value, f"{prefix}{getattr(config, ext.name_field)}.")
        elif dataclasses.is_dataclass(value):
            yield from leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value


def first_difference(stored: Any, given: Any, ignore: Collection[str] = ()
                     ) -> tuple[str, Any, Any] | None:
    """(path, stored value, given value) of the first field that differs, skipping `ignore`
    (a knob that only one of the two has differs from None).

    Both configs must be of one type; values compare with == (so 2 and 2.0 are equal).
    """
    a, b = dict(leaves(stored)), dict(leaves(given))
    for path in list(a) + [p for p in b if p not in a]:
        if path not in ignore and a.get(path) != b.get(path):
            return path, a.get(path), b.get(path)
    return None


def show(value: Any) -> str:
    """A value as one would type it after `--set k=`: YAML flow style (true, [0, 1], cpu)."""
    text = yaml.safe_dump(plain(value), default_flow_style=True, width=1 << 16).strip()
    return text.removesuffix("...").strip()

"""Checks a config section runs when it is built, so a bad value fails where it is given.

Every section's `__post_init__` makes one `Checks` with its own section name, so the message
names the full dotted path (`task.num_envs must be >= 1, got -5`) whether the section came from
a preset, a YAML file, a `--set` override or Python code.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import re
import types
import typing
from collections.abc import Iterable
from typing import Any, NoReturn

from darlei.errors import ConfigError, one_line, shown


def suggest(word: str, options: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest option, else ' (choose from a, b, c)'."""
    options = list(options)
    close = difflib.get_close_matches(word, options, n=1)
    return f" (did you mean {close[0]!r}?)" if close else f" (choose from {', '.join(options)})"


@functools.cache
def field_types(cls: type) -> dict[str, Any]:
    """The resolved type hints of a config dataclass (cached: sections are built often)."""
    return typing.get_type_hints(cls)


def _type_error(value: Any, tp: Any) -> str | None:
    """What is wrong with `value` as a `tp` (the field types configs use), or None."""
    if tp is bool:
        return None if isinstance(value, bool) else "true or false"
    if tp is int:
        return None if isinstance(value, int) and not isinstance(value, bool) else "an integer"
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return "a number"
        return None if math.isfinite(value) else "a finite number"
    if tp is str:
        return None if isinstance(value, str) else "a string"
    if dataclasses.is_dataclass(tp):
        return None if isinstance(value, tp) else f"a {tp.__name__}"  # type: ignore[union-attr]
    if typing.get_origin(tp) is tuple:
        return None if isinstance(value, tuple) else "a list"
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        wrong = [_type_error(value, arg) for arg in args]
        if None in wrong:
            return None
        # a value of one member's kind (a number for float) hears that member's rule alone
        kinds = [(int, float) if arg is float else arg for arg in args]
        near = [w for k, w in zip(kinds, wrong, strict=True)
                if isinstance(k, (type, tuple)) and isinstance(value, k)]
        return near[0] if near else " or ".join(w for w in wrong if w)
    return None


def _text(value: Any) -> str:
    """A value in a message as YAML would show it: lists in brackets, strings quoted."""
    if isinstance(value, (tuple, list)):  # the first values only: a list may be huge
        more = ", ..." if len(value) > 8 else ""
        return "[" + ", ".join(_text(v) for v in value[:8]) + more + "]"
    return shown(value)


class Checks:
    """The range checks of one built section; each failure is a ConfigError naming the field."""

    def __init__(self, obj: Any, section: str) -> None:
        self.obj = obj
        self.prefix = f"{section}." if section else ""
        self._types()

    def fail(self, name: str, rule: str, value: Any) -> NoReturn:
        """Raise '<section>.<name> must be <rule>, got <value>'."""
        raise ConfigError(f"{self.prefix}{name} must be {rule}, got {_text(value)[:80]}")

    def _types(self) -> None:
        for name, tp in field_types(type(self.obj)).items():
            value = getattr(self.obj, name)
            self._type(name, value, tp)

    def _type(self, where: str, value: Any, tp: Any) -> None:
        wrong = _type_error(value, tp)
        if wrong is not None:
            self.fail(where, wrong, value)
        if typing.get_origin(tp) is tuple:
            args = typing.get_args(tp)
            if len(args) == 2 and args[1] is Ellipsis:
                args = (args[0],) * len(value)
            elif len(value) != len(args):
                self.fail(where, f"{len(args)} values", value)
            for i, (v, a) in enumerate(zip(value, args, strict=True)):
                self._type(f"{where}[{i}]", v, a)

    # -- single values ------------------------------------------------------------------------

    def at_least(self, low: float, *names: str) -> None:
        """Each field is >= low (counts: 1 for 'at least one', 0 for 'none allowed')."""
        for name in names:
            value = getattr(self.obj, name)
            if value < low:
                self.fail(name, f">= {low:g}", value)

    def at_most(self, high: float, *names: str) -> None:
        """Each field is <= high: the sane bound of a count or duration, so an absurd value is
        refused here rather than allocated, or run on until the user kills it."""
        for name in names:
            value = getattr(self.obj, name)
            if value > high:
                raise ConfigError(f"{self.prefix}{name} must be <= {high:,g}, got "
                                  f"{_text(value)[:80]}")

    def positive(self, *names: str) -> None:
        """Each field is > 0."""
        for name in names:
            value = getattr(self.obj, name)
            if not value > 0:
                self.fail(name, "> 0", value)

    def within(self, low: float, high: float, *names: str) -> None:
        """Each field is in [low, high] (fractions: [0, 1]; projections: [-1, 1])."""
        for name in names:
            value = getattr(self.obj, name)
            if not low <= value <= high:
                self.fail(name, f"in [{low:g}, {high:g}]", value)

    def one_of(self, name: str, options: Iterable[str]) -> None:
        """The field is one of `options`, with the closest one suggested."""
        options = tuple(options)
        value = getattr(self.obj, name)
        if value not in options:
            close = difflib.get_close_matches(value, options, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{self.prefix}{name} must be one of {', '.join(options)}, got "
                              f"{shown(value)}{hint}")

    def matches(self, name: str, pattern: str, rule: str) -> None:
        """The field (a string) matches the regular expression `pattern` in full."""
        value = getattr(self.obj, name)
        if re.fullmatch(pattern, value) is None:
            self.fail(name, rule, value)

    # -- tuples -------------------------------------------------------------------------------

    def non_empty(self, *names: str) -> None:
        """Each tuple field holds at least one value."""
        for name in names:
            if not getattr(self.obj, name):
                self.fail(name, "a non-empty list", getattr(self.obj, name))

    def each_at_least(self, low: float, *names: str) -> None:
        """Every value of each tuple field is >= low."""
        for name in names:
            for i, value in enumerate(getattr(self.obj, name)):
                if value < low:
                    self.fail(f"{name}[{i}]", f">= {low:g}", value)

    def each_positive(self, *names: str) -> None:
        """Every value of each tuple field is > 0."""
        for name in names:
            for i, value in enumerate(getattr(self.obj, name)):
                if not value > 0:
                    self.fail(f"{name}[{i}]", "> 0", value)

    def distinct(self, *names: str) -> None:
        """No value repeats in each tuple field."""
        for name in names:
            values = getattr(self.obj, name)
            if len(set(values)) != len(values):
                self.fail(name, "a list of distinct values", values)


PLAIN_CHECK_ERRORS = (ValueError, TypeError, AssertionError)
"""What an entry's config dataclass may raise from its own checks when written without
`Checks` (a plain `raise ValueError(...)` or `assert` in `__post_init__`): a one-line
ConfigError too."""


def refused(where: str, entry: Any, kind: str, error: BaseException) -> str:
    """The one line for an entry's knobs refused by its config's own plain check."""
    why = one_line(error, f"{type(error).__name__} (no message)")
    return f"{where}: {why} (the knob check of the {kind} {entry.name!r}, from {entry.source})"


def resolve_options(obj: Any, name_field: str, options_field: str, registry: Any) -> Any:
    """Check that `obj.<name_field>` names an entry of `registry` and make `obj.<options_field>`
    that entry's config: its defaults when None, kept when it is one; the entry is returned.

    A config of another entry is dropped when it holds only its defaults (a `replace` of the
    name alone) and refused otherwise, so no knob is silently lost. Built frozen sections set
    the field with object.__setattr__, as their own __post_init__ may.
    """
    entry = registry.get(getattr(obj, name_field))
    opts = getattr(obj, options_field)
    cls = entry.config
    other = opts is not None and (cls is None or not isinstance(opts, cls))
    if other and not (dataclasses.is_dataclass(opts) and opts == type(opts)()):
        section = registry.key.rpartition(".")[0]
        raise ConfigError(f"{section}.{entry.name} has no knob of {type(opts).__name__} "
                          f"(they belong to another {registry.kind} than {entry.name!r})")
    if cls is None:
        opts = None
    elif opts is None or other:
        try:
            opts = cls()
        except PLAIN_CHECK_ERRORS as e:  # its defaults fail its own check
            section = registry.key.rpartition(".")[0]
            raise ConfigError(refused(f"{section}.{entry.name}", entry, registry.kind, e)) \
                from None
    object.__setattr__(obj, options_field, opts)
    return entry

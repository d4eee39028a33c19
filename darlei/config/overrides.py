"""Reading values into the typed config: YAML files, nested mappings and dotted overrides.

Every value is converted to its field's type (a typo in a key is an error with a suggestion,
never a silently ignored key), and each section is rebuilt once with all of its changes, so its
range checks (`schema.py`) see the final values, not a half-applied set of overrides.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Iterable
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import yaml

from darlei.config.checks import PLAIN_CHECK_ERRORS, field_types, refused, suggest
from darlei.config.schema import EXTENSIONS, LEGACY_KNOBS, Extension, RunConfig
from darlei.errors import ConfigError, one_line, shown
from darlei.io import write_text

_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


def _convert(value: Any, tp: Any, where: str) -> Any:
    """`value` (from YAML or a CLI string) as type `tp`, or a ConfigError naming `where`."""
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):  # type: ignore[arg-type]
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        return _from_dict(tp, value, where)  # type: ignore[arg-type]
    origin = typing.get_origin(tp)
    if origin is tuple:
        return _convert_tuple(value, typing.get_args(tp), where)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for arg in typing.get_args(tp):
            try:
                return _convert(value, arg, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0])
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in _TRUE + _FALSE:
            return value.lower() in _TRUE
        raise ConfigError(f"{where}: expected true or false, got {shown(value)}")
    if tp is int:
        return _convert_int(value, where)
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected a number, got {shown(value)}")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{where}: expected a number, got {shown(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        if isinstance(value, bool):  # YAML reads on/off (and yes/no) as booleans
            return "on" if value else "off"
        raise ConfigError(f"{where}: expected a string, got {shown(value)}")
    raise ConfigError(f"{where}: unsupported config type {tp!r}")


def _convert_int(value: Any, where: str) -> int:
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            try:
                number = float(value)  # '1e6'
            except ValueError:
                pass
            else:
                if number.is_integer():
                    return int(number)
    raise ConfigError(f"{where}: expected an integer, got {shown(value)}")


def _convert_tuple(value: Any, args: tuple[Any, ...], where: str) -> tuple[Any, ...]:
    """A list from YAML, or a string: '[0, 1]' (YAML), '0,1' (comma-separated) or '' (empty)."""
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("["):
            try:
                value = safe_load(text)
            except yaml.YAMLError as e:
                raise ConfigError(_yaml_error(f"{where}: {shown(text)}", e)) from None
        else:
            value = [p.strip() for p in text.split(",")] if text else []
    if not isinstance(value, (list, tuple)):
        value = [value]
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
    return tuple(_convert(v, a, f"{where}[{i}]")
                 for i, (v, a) in enumerate(zip(value, args, strict=True)))


def _from_dict(cls: type, data: dict[Any, Any], where: str = "") -> Any:
    data = _migrate(cls, data)
    names = _names(cls)
    hints = field_types(cls)
    ext = EXTENSIONS.get(cls)
    if ext is not None and isinstance(data.get(ext.name_field), str):
        ext.registry.get(data[ext.name_field])  # an unregistered name is named as such first
    kwargs = {}
    knobs: dict[str, Any] = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if ext is not None and key in ext.registry:
            knobs[key] = value
            continue
        if key not in names:
            raise ConfigError(f"unknown config key {shown(path)}{suggest(str(key), names)}")
        kwargs[key] = _convert(value, hints[key], path)
    if ext is not None and knobs:
        chosen = kwargs.get(ext.name_field, _default(cls, ext.name_field))
        kwargs[ext.options_field] = _knobs(ext, chosen, None, knobs, where)
    return cls(**kwargs)


def _names(cls: type) -> list[str]:
    """The keys a section may be given: its fields, less the field an extension's config is
    held in (written under the extension's name instead)."""
    ext = EXTENSIONS.get(cls)
    return [f.name for f in fields(cls) if ext is None or f.name != ext.options_field]


def _default(cls: type, name: str) -> Any:
    return next(f.default for f in fields(cls) if f.name == name)


def _knobs(ext: Extension, chosen: str, current: Any, knobs: dict[str, Any], where: str) -> Any:
    """The config of the extension `chosen` from the mappings `knobs` ({name: {knob: value}}),
    on top of `current` (its config so far, or None for its defaults)."""
    section = where.rstrip(".")
    for name in knobs:
        if name != chosen:
            raise ConfigError(f"{section}.{name}: knobs of the {ext.registry.kind} {name!r}, but "
                              f"{section}.{ext.name_field} is {chosen!r}")
    entry = ext.registry.get(chosen)
    prefix = f"{section}.{chosen}"
    if entry.config is None:
        raise ConfigError(f"{prefix}: the {ext.registry.kind} {chosen!r} has no knobs")
    value = knobs[chosen]
    try:
        if not isinstance(value, dict):
            raise ConfigError(f"{prefix}: expected a mapping, got {type(value).__name__}")
        base = current if isinstance(current, entry.config) else entry.config()
        return merge(base, value, f"{prefix}.")
    except ConfigError as e:  # its own checks name the generic field
        raise ConfigError(str(e).replace(f"{section}.{ext.options_field}.", f"{prefix}.")) \
            from None
    except PLAIN_CHECK_ERRORS as e:  # a plugin's own check, written without `Checks`
        raise ConfigError(refused(prefix, entry, ext.registry.kind, e)) from None


def _migrate(cls: type, data: dict[Any, Any], current: str | None = None) -> dict[Any, Any]:
    """A section mapping written by an earlier version (or a command line of one) with its
    extension knobs moved to `<entry>: {knob: value}` (schema.LEGACY_KNOBS), for the entry the
    mapping names, else `current` (the config's), else the default."""
    legacy = LEGACY_KNOBS.get(cls)
    if not legacy or not isinstance(data, dict) or not any(k in data for k in legacy):
        return data
    ext = EXTENSIONS[cls]
    out = {k: v for k, v in data.items() if k not in legacy}
    chosen = out.get(ext.name_field, current or _default(cls, ext.name_field))
    try:
        entry = ext.registry.get(chosen)
    except ConfigError:
        return out  # the name's own check reports it
    knob_names = {f.name for f in fields(entry.config)} if entry.config is not None else set()
    for old, new in legacy.items():
        if old not in data:
            continue
        owner, _, knob = new.rpartition(".")
        if (owner or chosen) == chosen and knob in knob_names:
            out.setdefault(chosen, {})[knob] = data[old]
    return out


def from_dict(data: dict[str, Any]) -> RunConfig:
    """A RunConfig from a nested mapping; missing keys take their defaults, unknown keys fail."""
    if not isinstance(data, dict):
        raise ConfigError("a config must be a mapping of sections")
    return _from_dict(RunConfig, data)


WRITTEN_BEFORE = {("evolution", "brain_exploration"): ("brain_rate", "merged")}
"""Keys whose default differs from what a darlei before them did: (section, key) -> (a key
written beside it since then, the value a complete dump without the key meant). Every stored
config (a run's, a checkpoint's, an exported table's) is a complete dump (`to_dict`), so one
that has the sibling and lacks the key was written before the key existed."""


def from_stored(data: dict[str, Any]) -> RunConfig:
    """A RunConfig from a complete dump that an earlier darlei may have written: a key added
    since with a new default takes the value that darlei's behaviour had (WRITTEN_BEFORE)."""
    if isinstance(data, dict):
        for (section, key), (sibling, old) in WRITTEN_BEFORE.items():
            part = data.get(section)
            if isinstance(part, dict) and sibling in part and key not in part:
                data = {**data, section: {**part, key: old}}
    return from_dict(data)


def plain(value: Any) -> Any:
    """`value` with dataclasses as dicts and tuples as lists: what YAML and JSON can hold; an
    extension's config appears under the extension's name (`task: {world: variable,
    variable: {...}}`)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        ext = EXTENSIONS.get(type(value))
        out = {}
        for f in fields(value):
            if ext is not None and f.name == ext.options_field:
                continue
            out[f.name] = plain(getattr(value, f.name))
        if ext is not None and getattr(value, ext.options_field) is not None:
            out[getattr(value, ext.name_field)] = plain(getattr(value, ext.options_field))
        return out
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [plain(v) for v in value]
    return value


def to_dict(config: Any) -> dict[str, Any]:
    """A plain nested mapping (lists for tuples) that YAML and JSON can hold."""
    return plain(config)


def dump_yaml(config: RunConfig, path: str | Path | None = None) -> str:
    """The config as YAML text; also written (atomically) to `path` when given."""
    text = yaml.safe_dump(to_dict(config), sort_keys=False)
    if path is not None:
        write_text(Path(path), text)
    return text


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases: `*name` repeats a node by reference, so a few
    lines of nested aliases expand to billions of values (a "billion laughs" document) that
    hang whatever walks them. A darlei config never needs one, so any alias is refused."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"aliases (*{str(event.anchor)[:40]}) are not allowed in a "
                "darlei config: write the value out", event.start_mark)
        return super().compose_node(parent, index)


def safe_load(text: str) -> Any:
    """yaml.safe_load without aliases (`_Loader`)."""
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _yaml_error(what: str, error: yaml.YAMLError) -> str:
    """'<what> is not valid YAML at line L, column C: <problem>', on one line."""
    mark = getattr(error, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    parts = (getattr(error, "context", None), getattr(error, "problem", None))
    problem = ", ".join(p for p in parts if p) or str(error)
    return one_line(f"{what} is not valid YAML{where}: {problem}")


def load_yaml_dict(path: str | Path) -> dict[str, Any]:
    """The raw mapping of a YAML config file, with a one-line error when it cannot be read."""
    try:
        data = safe_load(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"cannot read config {path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config {path} is not UTF-8 text") from None
    except yaml.YAMLError as e:
        raise ConfigError(_yaml_error(f"config {path}", e)) from None
    except RecursionError:
        raise ConfigError(f"config {path} is nested too deeply") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path} must be a mapping of sections")
    return data


def load_yaml(path: str | Path) -> RunConfig:
    """A RunConfig from a YAML file written by `dump_yaml` or by hand (defaults elsewhere)."""
    return from_dict(load_yaml_dict(path))


def merge(config: Any, data: dict[str, Any], _prefix: str = "") -> Any:
    """`config` with the fields present in the nested mapping `data` replaced, checked by type.

    Each section is rebuilt once with all its changes (one `replace`), so checks that relate two
    fields of a section (ppo.lr_min <= ppo.lr_max) see both new values. An extension named anew
    starts from its own defaults; its knobs are given under its name.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{_prefix.rstrip('.') or 'a config'}: expected a mapping, got "
                          f"{type(data).__name__}")
    ext = EXTENSIONS.get(type(config))
    data = _migrate(type(config), data,
                    getattr(config, ext.name_field) if ext is not None else None)
    names = _names(type(config))
    hints = field_types(type(config))
    changes: dict[str, Any] = {}
    knobs: dict[str, Any] = {}
    for key, value in data.items():
        path = f"{_prefix}{key}"
        if ext is not None and key in ext.registry:
            knobs[key] = value
            continue
        if key not in names:
            raise ConfigError(f"unknown config key {shown(path)}{suggest(str(key), names)}")
        inner = getattr(config, key)
        if dataclasses.is_dataclass(inner) and isinstance(value, dict):
            changes[key] = merge(inner, value, f"{path}.")
        else:
            changes[key] = _convert(value, hints[key], path)
    if ext is not None:
        before = getattr(config, ext.name_field)
        chosen = changes.get(ext.name_field, before)
        current = getattr(config, ext.options_field) if chosen == before else None
        if knobs:
            changes[ext.options_field] = _knobs(ext, chosen, current, knobs, _prefix)
        elif chosen != before:
            changes[ext.options_field] = None  # the new one's defaults
    return replace(config, **changes) if changes else config


def _check_path(cls: type, path: str, prefix: str = "") -> None:
    """ConfigError unless the dotted `path` names a field of the dataclass `cls` (or a knob of
    an extension registered for it)."""
    head, _, rest = path.partition(".")
    names = _names(cls)
    ext = EXTENSIONS.get(cls)
    if not rest and head in LEGACY_KNOBS.get(cls, {}):
        return  # an earlier version's spelling (task.terrain_length): moved by merge
    if ext is not None and head in ext.registry:
        entry = ext.registry.get(head)
        if entry.config is None:
            raise ConfigError(f"{prefix + head!r}: the {ext.registry.kind} {head!r} has no knobs")
        if not rest:
            raise ConfigError(f"config key {prefix + head!r} needs a knob: {prefix + head}.<knob>")
        _check_path(entry.config, rest, f"{prefix}{head}.")
        return
    if head not in names:
        raise ConfigError(f"unknown config key {shown(prefix + path)}{suggest(head, names)}")
    if rest:
        tp = field_types(cls)[head]
        if not dataclasses.is_dataclass(tp):
            raise ConfigError(f"config key {shown(prefix + head)} has no field {shown(rest)}")
        _check_path(tp, rest, f"{prefix}{head}.")  # type: ignore[arg-type]


def _nest(changes: dict[str, Any], path: str, value: Any) -> None:
    """Put `value` at the dotted `path` of the nested mapping `changes` (a later one wins)."""
    *heads, last = path.split(".")
    for head in heads:
        inner = changes.get(head)
        if not isinstance(inner, dict):
            inner = changes[head] = {}
        changes = inner
    changes[last] = value


def parse_assignment(assignment: str) -> tuple[str, Any]:
    """'section.field=value' -> ('section.field', value parsed as YAML, or the raw text)."""
    if "=" not in assignment:
        raise ConfigError(f"override {shown(assignment)} is not of the form section.field=value")
    path, raw = assignment.split("=", 1)
    try:
        value = safe_load(raw) if raw.strip() else raw
    except yaml.YAMLError:
        value = raw
    return path.strip(), value


def override(config: Any, assignments: Iterable[str]) -> Any:
    """`config` with each 'section.field=value' assignment applied (values parsed as YAML)."""
    changes: dict[str, Any] = {}
    for assignment in assignments:
        path, value = parse_assignment(assignment)
        _check_path(type(config), path)
        _nest(changes, path, value)
    return merge(config, changes)


def set_path(config: Any, path: str, value: Any, _prefix: str = "") -> Any:
    """`config` with the dotted field `path` set to `value` (converted to the field's type)."""
    _check_path(type(config), path, _prefix)
    changes: dict[str, Any] = {}
    _nest(changes, path, value)
    return merge(config, changes, _prefix)

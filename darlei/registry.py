"""One registry per kind of extension: worlds, selection strategies, fitness measures, executors,
networks.

An entry carries its name, what builds it, its own config dataclass (defaults and checks in its
`__post_init__`, reached from YAML and `--set` under the section that selects it, e.g.
`task.variable.terrain_length`; docs/config.md), a one-line summary and where it came from.
The config sections validate names against these registries, so there is no second list.

darlei's own entries are registered by the module each registry names (`builtins`), imported on
first use exactly as a plugin's would be; `Registry.add` registers one more from anywhere (a
test, a script). Other packages register theirs through Python entry points, one group per
kind (`darlei.worlds`, `darlei.selections`, `darlei.fitness`, `darlei.executors`,
`darlei.networks`): an entry
point names a module that registers its entries when imported, an `Entry`, or a function that
registers them when called (docs/plugins.md). A plugin that fails to load is named in one line
on stderr and kept in `broken`; every other entry works, and asking for a name it would have
registered says so. This module imports nothing of darlei but its errors, so every part can
look names up without importing the parts that build them.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, is_dataclass
from typing import Any

from darlei.errors import ConfigError, one_line

_LOG = logging.getLogger("darlei.plugins")


@dataclass(frozen=True)
class Entry:
    """One registered extension."""

    name: str
    """What the config calls it (`task.world=<name>`)."""
    build: Callable[..., Any]
    """What builds it; its signature is the kind's (docs/architecture.md)."""
    summary: str
    """One line for `darlei config --list` and the docs."""
    config: type | None = None
    """Its own frozen config dataclass, or None when it has no knobs."""
    source: str = "darlei"
    """Where it came from: darlei, or the module that registered it."""
    info: dict[str, Any] = field(default_factory=dict)
    """What the kind needs beyond a builder (a world's kind and observation size...)."""

    def default_config(self) -> Any:
        """Its config with every default, or None."""
        return self.config() if self.config is not None else None


class Registry:
    """The entries of one kind, by name, in registration order."""

    def __init__(self, kind: str, key: str, builtins: str, group: str,
                 plural: str | None = None) -> None:
        self.kind = kind
        """What an entry is, for messages ('world')."""
        self.plural = plural or f"{kind}s"
        """Several of them ('selection strategies')."""
        self.key = key
        """The config field that selects one ('task.world')."""
        self.builtins = builtins
        """The module that registers darlei's own entries."""
        self.group = group
        """The entry-point group other packages register theirs in ('darlei.worlds')."""
        self.broken: dict[str, str] = {}
        """Plugins of the group that failed to load: 'name = value' -> why, in one line."""
        self._entries: dict[str, Entry] = {}
        self._loaded = False
        self._source = "darlei"
        """Who registers now: darlei, or the distribution whose entry point is loading."""

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        importlib.import_module(self.builtins)
        for point in importlib.metadata.entry_points(group=self.group):
            label = f"{point.name} = {point.value}"
            dist = getattr(point, "dist", None)
            self._source = dist.name if dist is not None else point.value
            try:
                loaded = point.load()
                if isinstance(loaded, Entry):
                    self.add(loaded)
                elif callable(loaded) and not isinstance(loaded, type):
                    loaded()
            except Exception as e:  # a plugin's own bug: named, and the rest goes on
                self.broken[label] = one_line(f"{type(e).__name__}: {e}")
                _LOG.warning("darlei: the %s plugin %r (%s) failed to load and is left out: %s",
                             self.kind, point.name, point.value, self.broken[label])
            finally:
                self._source = "darlei"

    def add(self, entry: Entry, *, replace: bool = False) -> Entry:
        """Register `entry`; ConfigError for a name taken (unless `replace`) or a config that is
        not a dataclass."""
        self._load()
        if entry.name in self._entries and not replace:
            raise ConfigError(f"a {self.kind} named {entry.name!r} is registered already "
                              f"(by {self._entries[entry.name].source})")
        if not entry.name.isidentifier():
            raise ConfigError(f"a {self.kind} name must be an identifier, got {entry.name!r}")
        if entry.config is not None and not is_dataclass(entry.config):
            raise ConfigError(f"the config of {self.kind} {entry.name!r} must be a dataclass")
        if entry.source == "darlei" and self._source != "darlei":
            entry = dataclasses.replace(entry, source=self._source)
        module = getattr(entry.build, "__module__", None) or ""
        if entry.source == "darlei" and not module.startswith("darlei"):
            entry = dataclasses.replace(entry, source=module)  # a script's or a test's own
        self._entries[entry.name] = entry
        return entry

    def remove(self, name: str) -> None:
        """Unregister `name` (a test's own entry, after the test)."""
        self._entries.pop(name, None)

    def register(self, name: str, summary: str, config: type | None = None,
                 source: str = "darlei", **info: Any) -> Callable[[Callable[..., Any]], Any]:
        """A decorator that registers the function or class it decorates as `name`."""
        def wrap(build: Callable[..., Any]) -> Callable[..., Any]:
            self.add(Entry(name, build, summary, config, source, dict(info)))
            return build
        return wrap

    def get(self, name: str) -> Entry:
        """The entry called `name`; a one-line ConfigError naming the choices otherwise."""
        self._load()
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            import difflib

            close = difflib.get_close_matches(str(name), list(self._entries), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            broken = "".join(f"; the plugin {label} failed to load ({why})"
                             for label, why in self.broken.items())
            raise ConfigError(f"{self.key} must be one of {', '.join(self._entries)}, got "
                              f"{name!r}{hint}{broken}") from None

    def names(self) -> tuple[str, ...]:
        """Every registered name, in registration order."""
        self._load()
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._entries

    def __iter__(self) -> Iterator[Entry]:
        self._load()
        return iter(tuple(self._entries.values()))


WORLDS = Registry("world", "task.world", "darlei.worlds.registry", "darlei.worlds")
"""Worlds and evaluation tasks: build(task_config, seed, device) -> World."""
SELECTIONS = Registry("selection strategy", "evolution.selection",
                      "darlei.evolution.strategies", "darlei.selections", "selection strategies")
"""Parent-selection strategies: build(pool, rng, evolution_config) -> the parent's record."""
FITNESS = Registry("fitness measure", "train.fitness", "darlei.rl.fitness", "darlei.fitness")
"""Fitness measures: build(measures, options) -> float, from a training's measured figures."""
EXECUTORS = Registry("executor", "--executor", "darlei.execution.catalog", "darlei.executors")
"""Executors: build(run_config, options) -> Executor (darlei/execution/executors.py)."""

NETWORKS = Registry("network", "ppo.network", "darlei.rl.network_catalog", "darlei.networks")
"""Policy networks: build(obs_dim, act_dim, layouts, ppo_config) -> the actor-critic module
(darlei/rl/network_catalog.py; `layouts` are the task's token layouts when the entry's info
has `needs_layouts`)."""

REGISTRIES = (WORLDS, SELECTIONS, FITNESS, EXECUTORS, NETWORKS)
"""Every registry, for `darlei config --list`."""

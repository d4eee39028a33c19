"""darlei's fitness measures, registered in `darlei.registry.FITNESS` (`train.fitness`).

A measure turns what a training measured into the agent's one number, the tournament key:
`build(measures, options) -> float`, where `measures` maps mean_reward, mean_return,
mean_episode_length, forward_speed, eval_return, eval_episode_length, eval_speed (NaN when no
evaluation ran), env_steps and unstable_resets to floats, and `options` is the measure's own
config (None without one). A measure with `needs_eval=True` in its info needs
`train.eval_episodes` > 0; `check_measure` refuses, before any training, one that reads an
evaluation's figure without it (it would be NaN) or a key no training measures
(docs/plugins.md). This module imports no torch: configs check names against it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from darlei.errors import ConfigError
from darlei.registry import FITNESS, Entry

MEASURES = ("mean_reward", "mean_return", "mean_episode_length", "forward_speed",
            "eval_return", "eval_episode_length", "eval_speed", "env_steps", "unstable_resets")
"""The keys a measure's `measures` mapping holds."""


def _pick(key: str):
    def build(measures: Mapping[str, float], options: object = None) -> float:
        return float(measures[key])
    build.__doc__ = f"measures[{key!r}]"
    return build


for _key, _summary, _eval in (
        ("mean_reward", "the paper's: mean reward per env step over the fitness window", False),
        ("mean_return", "mean undiscounted return of the last 100 episodes", False),
        ("forward_speed", "mean speed towards the target (m/s) over the fitness window", False),
        ("eval_return", "mean return of the deterministic evaluation after training", True),
        ("eval_speed", "mean speed (m/s) of the deterministic evaluation after training", True)):
    FITNESS.add(Entry(_key, _pick(_key), _summary, info={"needs_eval": _eval}))


def fitness_of(key: str, measures: Mapping[str, float], options: object = None) -> float:
    """The measure `key` of a training's `measures`."""
    return float(FITNESS.get(key).build(measures, options))


def needs_eval(key: str) -> bool:
    """True for a measure of the deterministic evaluation."""
    return bool(FITNESS.get(key).info.get("needs_eval"))


class _Probe(Mapping[str, float]):
    """`measures` with 1.0 for every key, recording the keys a measure reads."""

    def __init__(self) -> None:
        self.read: list[str] = []

    def __getitem__(self, key: str) -> float:
        if key not in MEASURES:
            raise KeyError(key)
        self.read.append(key)
        return 1.0

    def __iter__(self) -> Iterator[str]:
        return iter(MEASURES)

    def __len__(self) -> int:
        return len(MEASURES)


def check_measure(train: Any) -> None:
    """ConfigError, before any training, when the measure of `train` (a TrainConfig) reads what
    its trainings will not have: a figure of the deterministic evaluation while none runs (no
    `needs_eval` in its info, `train.eval_episodes` 0: it would be NaN), or a key that is not
    one of MEASURES. The measure is called once on 1.0 for every figure (a measure is a pure
    function of them); an arithmetic error of its own there is left to the real call."""
    entry = FITNESS.get(train.fitness)
    probe = _Probe()
    what = f"train.fitness: the fitness measure {entry.name!r} (from {entry.source})"
    try:
        entry.build(probe, train.fitness_options)
    except KeyError as e:
        raise ConfigError(f"{what} reads measures[{e.args[0]!r}], which no training measures "
                          f"(the keys: {', '.join(MEASURES)})") from None
    except (ArithmeticError, ValueError, TypeError):
        pass
    evals = [k for k in probe.read if k.startswith("eval_")]
    if evals and train.eval_episodes < 1 and not entry.info.get("needs_eval"):
        raise ConfigError(f"{what} reads {evals[0]}, a figure of the deterministic evaluation, "
                          "which runs only with train.eval_episodes > 0: register the measure "
                          "with info={'needs_eval': True} (or set train.eval_episodes)")


"""darlei's fitness measures, registered in `darlei.registry.FITNESS` (`train.fitness`).

A measure turns what a training measured into the agent's one number, the tournament key:
`build(measures, options) -> float`, where `measures` maps mean_reward, mean_return,
mean_episode_length, forward_speed, eval_return, eval_episode_length, eval_speed (NaN when no
evaluation ran), env_steps and unstable_resets to floats, and `options` is the measure's own
config (None without one). A measure with `needs_eval=True` in its info needs
`train.eval_episodes` > 0. This module imports no torch: configs check names against it.
"""

from __future__ import annotations

from collections.abc import Mapping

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

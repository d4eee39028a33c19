"""TrainResult values made by hand, for tests of the store, the engine and the analysis."""

from __future__ import annotations

from darlei.contracts.result import TrainResult


def train_result(**fields: object) -> TrainResult:
    """A TrainResult with plausible figures; `fields` replaces any of them."""
    base: dict[str, object] = dict(
        fitness=1.5, mean_return=120.0, mean_episode_length=80.0, forward_speed=0.4,
        env_steps=1000, wall_s=2.5, env_steps_per_s=400.0, sim_fraction=0.5,
        learn_fraction=0.3, other_fraction=0.2, unstable_resets=1)
    base.update(fields)
    return TrainResult(**base)  # type: ignore[arg-type]



def finished(fitness: float | None = None, **fields: object) -> TrainResult | None:
    """The `result` of a hand-made AgentRecord: None for an agent without a finished training
    (no fitness and nothing else given), else a train_result with these figures."""
    if fitness is None and not fields:
        return None
    return train_result(fitness=float("nan") if fitness is None else fitness, **fields)

"""The typed result of training one creature: what crosses the process boundary back."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from darlei.errors import RunError
from darlei.io import finite


@dataclass(frozen=True)
class TrainResult:
    """Fitness and diagnostics of one training run (see docs/training.md)."""

    fitness: float
    """The measure `train.fitness` names (by default `mean_reward`, the paper's fitness)."""
    mean_return: float
    """Mean undiscounted return of the last 100 completed episodes (NaN if none ended)."""
    mean_episode_length: float
    """Mean length (control steps) of the last 100 completed episodes."""
    forward_speed: float
    """Mean speed towards the target (m/s) over the fitness window."""
    env_steps: int
    """Env steps of training done."""
    wall_s: float
    """Wall time of the training loop (s)."""
    env_steps_per_s: float
    """env_steps / wall_s."""
    sim_fraction: float
    """Share of the wall time spent inside task.step."""
    learn_fraction: float
    """Share spent in the policy's forward passes while acting, GAE and the PPO update."""
    other_fraction: float
    """The rest: buffers, bookkeeping, callbacks (progress bar, TensorBoard)."""
    unstable_resets: int
    """Worlds the task reset because their simulation blew up."""
    curve: tuple[dict[str, float], ...] = ()
    """One record per update: env_steps, fitness, mean_return, forward_speed, lr, kl, losses..."""
    checkpoint: str | None = None
    """Path of the saved checkpoint, if one was written."""
    interrupted: bool = False
    """True when training stopped early on Ctrl-C."""
    mean_reward: float = math.nan
    """Mean unscaled reward per env step over the last `train.fitness_window` env steps."""
    fitness_key: str = "mean_reward"
    """Which measure `fitness` is (train.fitness)."""
    inherited_from: str | None = None
    """The parent whose trained policy this training started from (darlei/rl/inherit.py);
    None: a fresh policy."""
    eval_return: float = math.nan
    """Mean return of the deterministic evaluation after training (NaN: none was run)."""
    eval_episode_length: float = math.nan
    """Mean episode length (control steps) of that evaluation."""
    eval_speed: float = math.nan
    """Mean speed towards the target (m/s) over the evaluation's steps."""
    precision: str = "float32"
    """What the update's trunk computed in: float32, bfloat16 (ppo.cpu_bfloat16 on the CPU) or
    float16 (ppo.mixed_precision on CUDA); what 'auto' resolved to on the training's machine."""
    processor: str | None = None
    """The chip it trained on (darlei/rl/device.py `processor`: the CPU model, or the GPU's
    name): float32 sums differ between CPU kinds, so the same seed gives the same fitness only
    on the same kind and precision. None: not recorded (results of before)."""
    zero_shot_fitness: float = math.nan
    """The fitness of the policy it started from, on its body, before any update
    (`train.zero_shot_steps` of acting without learning; the population brain's zero-shot
    fitness, docs/brain.md); NaN: not measured."""
    brain_version: int | None = None
    """The version of the run's population brain it started from (evolution.brain=shared);
    None: not a brain run."""
    behaviour: str | None = None
    """The behaviour descriptor as JSON text (darlei/rl/behaviour.py): foot contact frequencies
    over the fitness window, then the torso displacement per episode; None if not measured."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe mapping (NaN as None), curve included; `from_dict` reads it back."""
        return finite(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainResult:
        """The result `to_dict` wrote (None back to NaN for the float fields)."""
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = set(data) - set(names)
        if unknown:
            raise RunError(f"a training result has unknown fields: {', '.join(sorted(unknown))}")
        values: dict[str, Any] = {}
        for name, value in data.items():
            kind = names[name].type
            if value is None and kind == "float":
                value = math.nan
            elif name == "curve":
                value = tuple({k: math.nan if v is None else v for k, v in rec.items()}
                              for rec in value)
            values[name] = value
        return cls(**values)

    def summary(self) -> dict[str, Any]:
        """`to_dict` without the curve."""
        d = self.to_dict()
        d.pop("curve")
        return d

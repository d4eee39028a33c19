"""The result of training one creature, as the evolution store and the CLI consume it."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any


def finite(x: Any) -> Any:
    """JSON-safe copy: NaN and infinities become None (strict JSON has no NaN)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    return x


def write_json(path: Path, data: Any) -> None:
    """Write `data` as strict JSON (NaN as null), atomically via a temporary file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(finite(data), indent=1))
    tmp.replace(path)


@dataclass(frozen=True)
class TrainResult:
    """Fitness and diagnostics of one training run (see docs/training.md)."""

    fitness: float
    """Mean unscaled reward per env step over the last `train.fitness_window` env steps."""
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
    curve: tuple[dict[str, float], ...]
    """One record per update: env_steps, fitness, mean_return, forward_speed, lr, kl, losses..."""
    checkpoint: str | None
    """Path of the saved checkpoint, if one was written."""
    interrupted: bool = False
    """True when training stopped early on Ctrl-C."""

    def to_dict(self) -> dict:
        """A JSON-safe mapping (NaN as None), curve included."""
        return finite(dataclasses.asdict(self))

    def summary(self) -> dict:
        """`to_dict` without the curve."""
        d = self.to_dict()
        d.pop("curve")
        return d

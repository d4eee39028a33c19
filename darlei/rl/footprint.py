"""What one PPO training needs in memory, estimated from the config before anything is allocated.

Sizes past the machine used to fail seconds into allocation with a traceback (or be killed by
the kernel), and sizes past any sane use ran on silently: `check_training` refuses both in one
line, naming the fields and the estimate. Three parts, in float32:

- the rollout buffers: horizon x num_envs x (obs + 2 act + 8) (storage.py's tensors);
- the network: its parameters, their gradients and Adam's two moments (4 copies);
- the batches: the activations a minibatch keeps for the backward pass (about 3 copies of every
  layer's output), and one inference over all envs per step (one copy).

The simulator's own memory is checked where the model is compiled (darlei/sim/mujoco_cpu.py).
This module imports neither torch nor MuJoCo, so a command can check before loading them.
"""

from __future__ import annotations

from dataclasses import dataclass

from darlei.config import PPOConfig
from darlei.errors import ConfigError
from darlei.memory import available_memory, size_text

FLOAT = 4

LIMITS = {
    "task.num_envs": 262_144,
    "ppo.horizon": 65_536,
    "ppo.minibatch_size": 16_777_216,
    "ppo.hidden_sizes": 16_384,
}
"""Upper bounds, far above any use (the paper: 8192 envs x 16, layers of 256), for what memory
alone may allow on a big machine but no training could finish with."""

MIN_OBS, MIN_ACT = 15, 1
"""Observation and action sizes of the smallest creature (one motor): the floor the check uses
before a creature is known."""


@dataclass(frozen=True)
class Footprint:
    """Bytes each part of one training needs."""

    rollout: int
    network: int
    batches: int

    @property
    def total(self) -> int:
        return self.rollout + self.network + self.batches


def footprint(ppo: PPOConfig, num_envs: int, obs_dim: int = MIN_OBS,
              act_dim: int = MIN_ACT) -> Footprint:
    """The memory one training with `ppo` on `num_envs` envs needs, for a creature of these
    sizes."""
    n = num_envs
    rollout = ppo.horizon * n * (obs_dim + 2 * act_dim + 8) * FLOAT
    params, width = 0, obs_dim
    for h in ppo.hidden_sizes:
        params += (width + 1) * h
        width = h
    params += (width + 1) * (act_dim + 1) + act_dim
    hidden = sum(ppo.hidden_sizes) + obs_dim + act_dim
    batch = min(ppo.minibatch_size, ppo.horizon * n)
    batches = (3 * batch + n) * hidden * FLOAT
    return Footprint(rollout=rollout, network=4 * params * FLOAT, batches=batches)


def _blame(ppo: PPOConfig, n: int, part: str) -> tuple[str, str]:
    """(what the user set, what to lower) for the largest part."""
    if part == "rollout":
        return (f"ppo.horizon={ppo.horizon:,} with {n:,} envs", "ppo.horizon or task.num_envs")
    if part == "network":
        sizes = "[" + ",".join(str(h) for h in ppo.hidden_sizes) + "]"
        return f"ppo.hidden_sizes={sizes}", "ppo.hidden_sizes"
    return (f"ppo.minibatch_size={ppo.minibatch_size:,} with {n:,} envs and layers "
            f"{list(ppo.hidden_sizes)}", "ppo.minibatch_size, task.num_envs or ppo.hidden_sizes")


_WHAT = {"rollout": "the rollout buffers", "network": "the network and its optimizer",
         "batches": "the minibatch activations"}


def check_bounds(ppo: PPOConfig, num_envs: int) -> None:
    """ConfigError for a size past LIMITS."""
    values = {"task.num_envs": num_envs, "ppo.horizon": ppo.horizon,
              "ppo.minibatch_size": ppo.minibatch_size}
    for name, value in values.items():
        if value > LIMITS[name]:
            raise ConfigError(f"{name} must be <= {LIMITS[name]:,}, got {value:,}")
    for i, h in enumerate(ppo.hidden_sizes):
        if h > LIMITS["ppo.hidden_sizes"]:
            raise ConfigError(f"ppo.hidden_sizes[{i}] must be <= {LIMITS['ppo.hidden_sizes']:,}"
                              f", got {h:,}")
    if len(ppo.hidden_sizes) > 64:
        raise ConfigError(f"ppo.hidden_sizes must list at most 64 layers, got "
                          f"{len(ppo.hidden_sizes)}")


def check_training(ppo: PPOConfig, num_envs: int, obs_dim: int = MIN_OBS,
                   act_dim: int = MIN_ACT, *, workers: int = 1, have: int | None = None,
                   where: str = "this machine") -> None:
    """ConfigError when `workers` trainings at once would not fit in `have` bytes (default:
    the machine's available memory; `where` names what has them), or a size is past LIMITS.
    Without the creature's sizes the floor of the smallest creature is used."""
    fp = footprint(ppo, num_envs, obs_dim, act_dim)
    have = available_memory() if have is None else have
    need = fp.total * workers
    if have is not None and need > have:
        parts = {"rollout": fp.rollout, "network": fp.network, "batches": fp.batches}
        part = max(parts, key=lambda k: parts[k])
        given, lower = _blame(ppo, num_envs, part)
        every = f" for {workers} workers at once" if workers > 1 else ""
        more = " or the workers" if workers > 1 else ""
        raise ConfigError(
            f"{given} needs ~{size_text(parts[part])} for {_WHAT[part]} (~{size_text(need)} in "
            f"all{every}); {where} has {size_text(have)} available: lower {lower}{more}")
    check_bounds(ppo, num_envs)

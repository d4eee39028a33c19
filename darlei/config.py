"""The one typed configuration of darlei: frozen dataclasses, presets, YAML and overrides.

A run is described by one `RunConfig`, made of sections that mirror the package layout. Presets
(`smoke`, `demo`, `paper`) are complete `RunConfig` values; any field can be overridden with a
dotted `section.field=value` string, checked against the field's type, so a typo is an error
with a suggestion rather than a silently ignored key.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from darlei.errors import ConfigError


@dataclass(frozen=True)
class MorphologyConfig:
    """The UNIMAL design space (spec/unimal.md §2.2) and the rules of growth and mutation."""

    max_limbs: int = 10
    """Most limbs (capsules) a creature may have, torso excluded."""
    init_limbs: tuple[int, int] = (2, 8)
    """Inclusive range of the target limb count drawn for a random creature (spec §9.1)."""
    torso_radius: float = 0.10
    """Radius of the spherical torso (m)."""
    limb_radius: float = 0.05
    """Radius of every capsule limb (m)."""
    limb_lengths: tuple[float, ...] = (0.2, 0.3, 0.4)
    """Allowed capsule lengths (m)."""
    densities: tuple[float, ...] = (500.0, 600.0, 700.0, 800.0, 900.0, 1000.0)
    """Allowed densities (kg/m^3) of the torso and of the limbs (one value shared by all limbs)."""
    gears: tuple[float, ...] = (150.0, 200.0, 250.0, 300.0)
    """Allowed motor gears: torque = gear x control, control in [-1, 1]."""
    joint_ranges: tuple[tuple[float, float], ...] = (
        (-30, 0), (0, 30), (-30, 30), (-45, 45), (-45, 0), (0, 45), (-60, 0),
        (0, 60), (-60, 60), (-90, 0), (0, 90), (-60, 30), (-30, 60),
    )  # fmt: skip
    """Allowed (low, high) hinge ranges in degrees, drawn independently per hinge."""
    floor_clearance: float = 0.05
    """Gap (m) between the creature's lowest point and the floor in its initial pose."""
    grow_attempts: int = 50
    """Attempts of `grow_limb` before it reports that no limb fits."""
    mutation_attempts: int = 20
    """Attempts of one mutation before the child is reported as not mutable."""
    candidate_factor: int = 10
    """The initial pool draws candidate_factor x P candidates and keeps P unique ones."""
    settle_time: float = 1.0
    """Seconds a new creature is simulated on the floor with zero control to check stability."""
    settle_max_velocity: float = 100.0
    """Largest generalized velocity allowed during the settle check."""


@dataclass(frozen=True)
class TaskConfig:
    """The batched locomotion task: simulation, arena, observation and reward (spec/darlei.md §2)."""

    backend: str = "cpu"
    """Physics backend: 'cpu' (MuJoCo C on a thread pool), 'warp' (MuJoCo Warp) or 'auto'."""
    num_envs: int = 4096
    """Parallel environments (copies of one creature)."""
    nthread: int = 0
    """Simulation threads of the CPU backend (0: all cores)."""
    timestep: float = 1.0 / 240.0
    """MuJoCo timestep (s)."""
    substeps: int = 4
    """Physics steps per control step: 4 x 1/240 s gives control at 60 Hz, as the original."""
    episode_length: int = 1000
    """Control steps before an episode is cut by the time limit."""
    env_radius: float = 5.0
    """Half the width of each env's cell (m): neighbouring agents start 2 x radius apart."""
    collisions: bool = False
    """Let agents of neighbouring envs collide (they then share a world)."""
    target_distance: float = 1000.0
    """Distance (m) of the target along +x from each env's own origin."""
    termination_fraction: float = 0.5
    """An episode ends when the torso falls below this fraction of its initial height."""
    full_foot_wrench: bool = False
    """Observe the 3-D force and torque of each foot instead of their magnitudes."""
    reset_joint_noise: float = 0.2
    """Half-width (rad) of the uniform noise on joint positions at reset."""
    reset_velocity_noise: float = 0.1
    """Half-width (rad/s) of the uniform noise on joint velocities at reset."""
    dof_velocity_scale: float = 0.2
    """Scale of joint velocities in the observation (and in the energy cost)."""
    contact_force_scale: float = 0.1
    """Scale of foot forces and torques in the observation."""
    progress_weight: float = 1.0
    """Weight of the speed towards the target (m/s)."""
    alive_reward: float = 0.5
    """Reward per step for not having fallen."""
    up_reward: float = 0.1
    """Reward when the torso's up projection exceeds `up_threshold`."""
    up_threshold: float = 0.93
    """Up projection above which `up_reward` is paid."""
    heading_weight: float = 0.5
    """Reward for facing the target (full above `heading_threshold`)."""
    heading_threshold: float = 0.8
    """Heading projection above which the full heading reward is paid."""
    action_cost: float = 0.005
    """Cost per unit of squared action."""
    energy_cost: float = 0.05
    """Cost per unit of |action x scaled joint velocity|."""
    joint_limit_cost: float = 0.1
    """Cost per joint whose scaled position exceeds `joint_limit_threshold`."""
    joint_limit_threshold: float = 0.99
    """Scaled joint position above which a joint counts as at its limit."""
    death_cost: float = -2.0
    """Reward of the step in which the creature falls (replaces the others)."""
    max_velocity: float = 100.0
    """A world whose generalized velocity exceeds this (or is NaN) is unstable and is reset."""
    friction_cone: str = "model"
    """'model' (the MJCF's own, MuJoCo's default pyramidal), 'pyramidal' or 'elliptic' (on which
    the CPU and MuJoCo Warp backends agree step by step, docs/warp.md)."""
    max_unstable_fraction: float = 0.05
    """SimulationError when more than this fraction of the last 100 steps' env steps blew up."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters; the defaults are the Isaac Gym Ant / rl_games values (spec §3.1)."""

    hidden_sizes: tuple[int, ...] = (256, 128, 64)
    """Widths of the shared actor-critic MLP."""
    activation: str = "elu"
    """Hidden activation: 'elu', 'relu' or 'tanh'."""
    init_log_std: float = 0.0
    """Initial state-independent log standard deviation of the policy."""
    normalize_input: bool = True
    """Normalize observations with running statistics."""
    normalize_value: bool = True
    """Normalize value targets with running statistics."""
    obs_clip: float = 5.0
    """Clamp normalized observations to +-obs_clip."""
    reward_scale: float = 0.01
    """Rewards are multiplied by this for learning only."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_ratio: float = 0.2
    """PPO clip for the policy ratio and (if clip_value) the value."""
    clip_value: bool = True
    """Clip the value loss around the old value."""
    critic_coef: float = 2.0
    """Critic loss coefficient (rl_games applies 0.5 x critic_coef)."""
    entropy_coef: float = 0.0
    """Entropy bonus coefficient."""
    bounds_loss_coef: float = 1e-4
    """Penalty on policy means outside +-bounds_soft."""
    bounds_soft: float = 1.1
    """Soft bound for the bounds loss."""
    learning_rate: float = 3e-4
    """Initial learning rate."""
    lr_schedule: str = "adaptive"
    """'adaptive' (KL-driven, rl_games legacy) or 'fixed'."""
    kl_threshold: float = 0.008
    """Target KL of the adaptive schedule."""
    lr_min: float = 1e-6
    """Lower bound of the adaptive learning rate."""
    lr_max: float = 1e-2
    """Upper bound of the adaptive learning rate."""
    mini_epochs: int = 4
    """Passes over each batch."""
    minibatch_size: int = 32768
    """Samples per minibatch (capped by the batch size)."""
    horizon: int = 16
    """Control steps per env per update."""
    grad_norm: float = 1.0
    """Gradient-norm limit, applied only when truncate_grads is set."""
    truncate_grads: bool = False
    """Clip gradients to grad_norm (off in the Ant defaults)."""
    mixed_precision: bool = True
    """Use autocast where the device supports it (CUDA); ignored on the CPU."""
    value_bootstrap: bool = True
    """Bootstrap the value of time-limit truncations."""
    normalize_advantage: bool = True
    """Standardize advantages over each batch (rl_games' normalize_advantage, on for the Ant)."""


@dataclass(frozen=True)
class TrainConfig:
    """How long one creature is trained and how its fitness is measured."""

    total_steps: int = 30_000_000
    """Env steps of training per creature (the paper's 30M; DARLEI's code ran 26.3M)."""
    fitness_window: int = 100_000
    """Fitness is the mean reward over this many final env steps of training."""
    device: str = "auto"
    """Torch device for the policy: 'auto', 'cpu', 'cuda' or 'cuda:N'."""
    torch_threads: int = 0
    """Torch intra-op threads (0: one per core)."""


@dataclass(frozen=True)
class EvolutionConfig:
    """Asynchronous tournament evolution (spec/darlei.md §5)."""

    population: int = 100
    """P: creatures in the initial population."""
    tournaments_per_generation: int = 50
    """T: children per generation; the aging window slides by T."""
    generations: int = 10
    """Generations after the initial population: P + T x generations agents in all."""
    participants: int = 4
    """Agents drawn (uniformly, with replacement) for each tournament."""
    workers: int = 1
    """Concurrent trainings (worker processes)."""
    gpus: tuple[int, ...] = ()
    """GPU indices to place workers on, round-robin (empty: CPU)."""
    workers_per_gpu: int = 1
    """Workers per GPU when gpus is set."""
    max_retries: int = 2
    """Retries of a training whose worker died or raised, before the agent is marked failed."""
    job_timeout_s: float = 0.0
    """A training running longer than this (s) is killed and retried (0: no limit)."""


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines a run; stored with the run so it can be reproduced."""

    seed: int = 0
    """Root seed of every random draw of the run."""
    morphology: MorphologyConfig = field(default_factory=MorphologyConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    evolution: EvolutionConfig = field(default_factory=EvolutionConfig)


def _paper() -> RunConfig:
    return RunConfig(
        task=TaskConfig(num_envs=8192, backend="auto"),
        ppo=PPOConfig(horizon=16),
        # The paper's 30M steps; DARLEI's code stopped after 201 epochs = 26.3M (spec §3.3).
        train=TrainConfig(total_steps=30_000_000),
        evolution=EvolutionConfig(population=100, tournaments_per_generation=50, generations=10,
                                  workers_per_gpu=5),
    )


def _demo() -> RunConfig:
    return RunConfig(
        task=TaskConfig(num_envs=256),
        ppo=PPOConfig(horizon=32),
        train=TrainConfig(total_steps=1_000_000, fitness_window=100_000),
        evolution=EvolutionConfig(population=10, tournaments_per_generation=5, generations=3,
                                  workers=2),
    )


def _smoke() -> RunConfig:
    return RunConfig(
        task=TaskConfig(num_envs=64, episode_length=200),
        ppo=PPOConfig(horizon=16, minibatch_size=1024),
        train=TrainConfig(total_steps=16_384, fitness_window=4096),
        evolution=EvolutionConfig(population=4, tournaments_per_generation=2, generations=2,
                                  workers=2),
    )


PRESETS: dict[str, typing.Callable[[], RunConfig]] = {
    "smoke": _smoke,
    "demo": _demo,
    "paper": _paper,
}


def preset(name: str) -> RunConfig:
    """The preset called `name`."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown preset {name!r}{_suggest(name, PRESETS)}") from None


def _suggest(word: str, options: typing.Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else f" (choose from {', '.join(options)})"


def _convert(value: Any, tp: Any, where: str) -> Any:
    """`value` (from YAML or a CLI string) as type `tp`, or a ConfigError naming `where`."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        return _from_dict(tp, value, where)
    if origin is tuple:
        args = typing.get_args(tp)
        if isinstance(value, str):
            value = yaml.safe_load(value) if value.strip() else []
        if not isinstance(value, (list, tuple)):
            value = [value]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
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
        if isinstance(value, str) and value.lower() in ("true", "yes", "on", "1", "false", "no", "off", "0"):
            return value.lower() in ("true", "yes", "on", "1")
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(float(value)) if float(value).is_integer() else int(value)
            except ValueError:
                pass
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    raise ConfigError(f"{where}: unsupported config type {tp!r}")


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _from_dict(cls: type, data: dict[str, Any], where: str = "") -> Any:
    hints = _hints(cls)
    names = [f.name for f in fields(cls)]
    kwargs = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if key not in names:
            raise ConfigError(f"unknown config key {path!r}{_suggest(str(key), names)}")
        kwargs[key] = _convert(value, hints[key], path)
    return cls(**kwargs)


def from_dict(data: dict[str, Any]) -> RunConfig:
    """A RunConfig from a nested mapping; missing keys take their defaults, unknown keys fail."""
    if not isinstance(data, dict):
        raise ConfigError("a config must be a mapping of sections")
    return _from_dict(RunConfig, data)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def to_dict(config: Any) -> dict[str, Any]:
    """A plain nested mapping (lists for tuples) that YAML and JSON can hold."""
    return _plain(dataclasses.asdict(config))


def dump_yaml(config: RunConfig, path: str | Path | None = None) -> str:
    """The config as YAML text; also written to `path` when given."""
    text = yaml.safe_dump(to_dict(config), sort_keys=False)
    if path is not None:
        Path(path).write_text(text)
    return text


def load_yaml_dict(path: str | Path) -> dict[str, Any]:
    """The raw mapping of a YAML config file, with a clear error when it cannot be read."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"cannot read config {path}: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"config {path} is not valid YAML: {e}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path} must be a mapping of sections")
    return data


def load_yaml(path: str | Path) -> RunConfig:
    """A RunConfig from a YAML file written by `dump_yaml` or by hand (defaults elsewhere)."""
    return from_dict(load_yaml_dict(path))


def merge(config: Any, data: dict[str, Any], _prefix: str = "") -> Any:
    """`config` with the fields present in the nested mapping `data` replaced, checked by type."""
    for key, value in data.items():
        inner = getattr(config, key, None) if isinstance(key, str) else None
        if dataclasses.is_dataclass(inner) and isinstance(value, dict):
            config = replace(config, **{key: merge(inner, value, f"{_prefix}{key}.")})
        else:
            config = set_path(config, str(key), value, _prefix)
    return config


def override(config: Any, assignments: typing.Iterable[str]) -> Any:
    """`config` with each 'section.field=value' assignment applied (values parsed as YAML)."""
    for assignment in assignments:
        if "=" not in assignment:
            raise ConfigError(f"override {assignment!r} is not of the form section.field=value")
        path, raw = assignment.split("=", 1)
        try:
            value = yaml.safe_load(raw) if raw.strip() else raw
        except yaml.YAMLError:
            value = raw
        config = set_path(config, path.strip(), value)
    return config


def set_path(config: Any, path: str, value: Any, _prefix: str = "") -> Any:
    """`config` with the dotted field `path` set to `value` (converted to the field's type)."""
    head, _, rest = path.partition(".")
    full = f"{_prefix}{path}"
    names = [f.name for f in fields(config)]
    if head not in names:
        raise ConfigError(f"unknown config key {full!r}{_suggest(head, names)}")
    if rest:
        inner = getattr(config, head)
        if not dataclasses.is_dataclass(inner):
            raise ConfigError(f"config key {_prefix}{head!r} has no field {rest!r}")
        return replace(config, **{head: set_path(inner, rest, value, f"{_prefix}{head}.")})
    return replace(config, **{head: _convert(value, _hints(type(config))[head], full)})

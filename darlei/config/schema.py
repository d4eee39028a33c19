"""The typed config of a run: one frozen dataclass per section; the defaults are the `demo` preset.

Each section checks its own values when it is built (`__post_init__`), so a negative count, a
fraction above 1 or an unknown backend fails at once with the field's full dotted name, wherever
the value came from (preset, YAML file, `--set`, Python). `presets.py` writes the other presets
as changes from these defaults; `overrides.py` reads YAML and dotted overrides into them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from darlei.config.checks import Checks, resolve_options
from darlei.errors import ConfigError
from darlei.registry import FITNESS, NETWORKS, SELECTIONS, WORLDS

BACKENDS = ("cpu", "warp", "auto")
"""Physics backends of `task.backend`."""
FRICTION_CONES = ("model", "pyramidal", "elliptic")
"""Values of `task.friction_cone`."""
FALL_REFERENCES = ("auto", "initial", "settled")
"""Values of `task.fall_reference`."""
FILTER_PARENT_MODES = ("model", "on", "off")
"""Values of `task.filter_parent`."""
MODEL_TIMESTEP = "model"
"""`task.timestep` that keeps each body's own MJCF timestep."""
ACTIVATIONS = ("elu", "relu", "tanh")
"""Hidden activations of `ppo.activation`."""
LR_SCHEDULES = ("adaptive", "fixed")
"""Learning-rate schedules of `ppo.lr_schedule`."""
CPU_BFLOAT16_MODES = ("auto", "on", "off")
"""Values of `ppo.cpu_bfloat16`: auto is on where the CPU has bfloat16 matrix units (AMX)."""
DEVICE_PATTERN = r"auto|cpu|cuda(:\d+)?"
MAX_STEPS = 10**12
"""The most env steps a training may be given: ~12 days at 1M steps/s (the paper: 30M)."""
BRAIN_MODES = ("none", "shared")
"""What `evolution.brain` may name: no population brain, or one shared by every body."""
BRAIN_EXPLORATION = ("merged", "fresh")
"""What `evolution.brain_exploration` may name: the brain's exploration noise (its policy's
log standard deviations) stepped by every merge like any weight, or never stepped, so every
child starts from the initial noise (ppo.init_log_std) as one trained from scratch does."""
INHERIT_MODES = ("none", "parent")
"""What `evolution.inherit` may name: a child trains from scratch, or from its parent's policy."""
"""The torch device names `train.device` accepts."""


@dataclass(frozen=True)
class MorphologyConfig:
    """The UNIMAL design space of DERL and the rules of growth and mutation (docs/morphology.md)."""

    max_limbs: int = 10
    """Most limbs (capsules) a creature may have, torso excluded."""
    init_limbs: tuple[int, int] = (2, 8)
    """Inclusive range of the target limb count drawn for a random creature (capped by
    max_limbs)."""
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
    """Allowed (low, high) hinge ranges in whole degrees within [-180, 180], drawn independently
    per hinge."""
    floor_clearance: float = 0.05
    """Gap (m) between the creature's lowest point and the floor in its initial pose."""
    grow_attempts: int = 50
    """Attempts of `grow_limb` before it reports that no limb fits."""
    mutation_attempts: int = 20
    """Attempts of one mutation before the child is reported as not mutable (0: none)."""
    candidate_factor: int = 10
    """The initial pool draws candidate_factor x P candidates and keeps P unique ones."""
    settle_time: float = 1.0
    """Seconds a new creature is simulated on the floor with zero control to check stability."""
    settle_max_velocity: float = 100.0
    """Largest generalized velocity allowed during the settle check."""

    def __post_init__(self) -> None:
        c = Checks(self, "morphology")
        c.at_least(1, "max_limbs", "grow_attempts", "candidate_factor")
        c.at_least(0, "mutation_attempts")
        c.at_most(1000, "max_limbs")
        c.at_most(1_000_000, "grow_attempts", "mutation_attempts")
        c.at_most(10_000, "candidate_factor")
        c.at_most(3600, "settle_time")
        c.each_at_least(1, "init_limbs")
        if self.init_limbs[0] > self.init_limbs[1]:
            c.fail("init_limbs", "[low, high] with low <= high", self.init_limbs)
        c.positive("torso_radius", "limb_radius", "settle_max_velocity")
        c.at_least(0, "floor_clearance", "settle_time")
        c.non_empty("limb_lengths", "densities", "gears", "joint_ranges")
        c.each_positive("limb_lengths", "densities", "gears")
        for i, (low, high) in enumerate(self.joint_ranges):
            if not (float(low).is_integer() and float(high).is_integer()
                    and -180 <= low < high <= 180):
                c.fail(f"joint_ranges[{i}]", "[low, high] in whole degrees with "
                       "-180 <= low < high <= 180", (low, high))


@dataclass(frozen=True)
class TaskConfig:
    """The batched locomotion task: simulation, arena, observation and reward (docs/task.md)."""

    backend: str = "cpu"
    """Physics backend: 'cpu' (MuJoCo C on a thread pool), 'warp' (MuJoCo Warp) or 'auto'."""
    num_envs: int = 256
    """Parallel environments (copies of one creature); the paper's 8192 is the `paper` preset."""
    nthread: int = 0
    """Simulation threads of the CPU backend (0: all cores)."""
    timestep: float | str = 1.0 / 240.0
    """MuJoCo timestep (s) the task gives every body, or 'model': each body keeps its MJCF's own
    (darlei's genomes are written with DERL's 0.005 s; docs/task.md). The task never changes a
    body's integrator."""
    substeps: int = 4
    """Physics steps per control step: 4 x 1/240 s gives control at 60 Hz, as the original."""
    episode_length: int = 1000
    """Control steps before an episode is cut by the time limit."""
    random_episode_start: bool = True
    """Start training with each env's episode clock drawn from [0, episode_length), so episodes
    end out of step and the fitness window sees every phase of an episode (docs/task.md)."""
    env_radius: float = 5.0
    """Half the width of each env's cell (m): neighbouring agents start 2 x radius apart."""
    collisions: bool = False
    """Let agents of neighbouring envs collide (they then share a world)."""
    target_distance: float = 1000.0
    """Distance (m) of the target along +x from each env's own origin."""
    termination_fraction: float = 0.5
    """An episode ends when the torso falls below this fraction of its reference height
    (`fall_reference`)."""
    fall_reference: str = "auto"
    """The height the fall threshold is a fraction of: 'initial' (the root's pos z in the MJCF,
    the paper's rule), 'settled' (the torso height once the body has settled on the floor with
    zero control, measured at load) or 'auto': initial for a body that starts standing (lowest
    point <= 0.1 m above the floor, as darlei places its creatures), settled for one spawned
    higher (DERL's files: 0.2 m) (docs/task.md)."""
    filter_parent: str = "model"
    """Contacts between a parent and a child body: 'model' (the MJCF's filterparent flag), 'on'
    (filtered: MuJoCo's default, darlei's genomes, DERL's training) or 'off' (they collide)."""
    floor_friction: float = 0.0
    """Sliding friction of the floor (every plane on worldbody); 0 keeps the MJCF's own (0.7 in
    darlei's genomes); the `paper` preset sets DARLEI's ground, 1.0."""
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
    """Up projection (in [-1, 1]) above which `up_reward` is paid."""
    heading_weight: float = 0.5
    """Reward for facing the target (full above `heading_threshold`)."""
    heading_threshold: float = 0.8
    """Heading projection (in [-1, 1]) above which the full heading reward is paid."""
    action_cost: float = 0.005
    """Cost (>= 0) per unit of squared action."""
    energy_cost: float = 0.05
    """Cost (>= 0) per unit of |action x scaled joint velocity|."""
    joint_limit_cost: float = 0.1
    """Cost (>= 0) per joint whose scaled position exceeds `joint_limit_threshold`."""
    joint_limit_threshold: float = 0.99
    """Scaled joint position (in [0, 1]) above which a joint counts as at its limit."""
    death_cost: float = -2.0
    """Reward of the step in which the creature falls (replaces the others)."""
    max_velocity: float = 100.0
    """A world whose generalized velocity exceeds this (or is NaN) is unstable and is reset."""
    friction_cone: str = "model"
    """'model' (the MJCF's own, MuJoCo's default pyramidal), 'pyramidal' or 'elliptic' (on which
    the CPU and MuJoCo Warp backends agree step by step, docs/warp.md)."""
    max_unstable_fraction: float = 0.05
    """SimulationError when more than this fraction of the last 100 steps' env steps blew up."""
    world: str = "flat"
    """The world or evaluation task (darlei.registry.WORLDS; docs/worlds.md): 'flat' (the
    paper's ground plane), 'variable' (DERL's corridors of hills, steps and rubble, with a
    height map), 'manipulation' (variable terrain and a box to push to a goal), one of DERL's
    evaluation tasks, or a plugin's world."""
    world_options: Any = None
    """The selected world's own config (its entry's dataclass, darlei/worlds/options.py), with
    its defaults when not given; written `task.<world>.<knob>` in YAML and `--set`
    (`task.variable.terrain_length=80`); None for a world without knobs."""

    def __post_init__(self) -> None:
        c = Checks(self, "task")
        c.one_of("backend", BACKENDS)
        c.one_of("friction_cone", FRICTION_CONES)
        c.one_of("fall_reference", FALL_REFERENCES)
        c.one_of("filter_parent", FILTER_PARENT_MODES)
        c.at_least(1, "num_envs", "substeps", "episode_length")
        c.at_least(0, "nthread")
        c.at_most(1000, "substeps")
        c.at_most(10_000_000, "episode_length")
        c.at_most(4096, "nthread")
        if isinstance(self.timestep, str):
            if self.timestep != MODEL_TIMESTEP:
                c.fail("timestep", f"a number of seconds or {MODEL_TIMESTEP!r}", self.timestep)
        else:
            c.positive("timestep")
        c.positive("env_radius", "target_distance", "max_velocity")
        c.within(0, 1, "termination_fraction", "joint_limit_threshold", "max_unstable_fraction")
        c.within(-1, 1, "up_threshold", "heading_threshold")
        c.at_least(0, "reset_joint_noise", "reset_velocity_noise", "dof_velocity_scale",
                   "contact_force_scale", "action_cost", "energy_cost", "joint_limit_cost",
                   "floor_friction")
        resolve_options(self, "world", "world_options", WORLDS)
        if self.world != "flat" and self.collisions:
            c.fail("world", "'flat' while task.collisions is true (agents sharing a world "
                   "beyond the flat one are not built yet)", self.world)


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters; the defaults are the Isaac Gym Ant / rl_games values DARLEI used,
    but for the horizon (32 here, 16 in the `paper` preset)."""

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
    """Discount factor, in [0, 1]."""
    gae_lambda: float = 0.95
    """GAE lambda, in [0, 1]."""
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
    """Upper bound of the adaptive learning rate (>= lr_min)."""
    mini_epochs: int = 4
    """Passes over each batch."""
    minibatch_size: int = 32768
    """Samples per minibatch (capped by the batch size)."""
    horizon: int = 32
    """Control steps per env per update (the paper's 16 is the `paper` preset)."""
    grad_norm: float = 1.0
    """Gradient-norm limit, applied only when truncate_grads is set."""
    truncate_grads: bool = False
    """Clip gradients to grad_norm (off in the Ant defaults)."""
    mixed_precision: bool = True
    """Autocast to float16 (with a gradient scaler) in the update on CUDA; ignored on the CPU
    (see cpu_bfloat16)."""
    cpu_bfloat16: str = "auto"
    """The update's trunk in bfloat16 on the CPU (the heads, losses and optimizer stay float32):
    'auto' is on where the CPU multiplies bfloat16 in hardware (AMX tiles), where it halves the
    trunk's cost; 'on' forces it (slow where emulated), 'off' keeps float32 (docs/training.md)."""
    value_bootstrap: bool = True
    """Bootstrap the value of time-limit truncations."""
    normalize_advantage: bool = True
    """Standardize advantages over each batch (rl_games' normalize_advantage, on for the Ant)."""
    network: str = "mlp"
    """The actor-critic (darlei.registry.NETWORKS, darlei/rl/network_catalog.py): 'mlp', the
    paper's MLP over the flat observation (ppo.hidden_sizes), or 'limbs', one set of weights
    over limb tokens that takes any body (ppo.limbs.<knob>; docs/brain.md), or a plugin's."""
    network_options: Any = None
    """The selected network's own config, written `ppo.<network>.<knob>`; None for the MLP."""

    def __post_init__(self) -> None:
        c = Checks(self, "ppo")
        c.non_empty("hidden_sizes")
        c.each_at_least(1, "hidden_sizes")
        c.one_of("activation", ACTIVATIONS)
        c.one_of("lr_schedule", LR_SCHEDULES)
        c.one_of("cpu_bfloat16", CPU_BFLOAT16_MODES)
        c.positive("obs_clip", "reward_scale", "clip_ratio", "bounds_soft", "learning_rate",
                   "kl_threshold", "lr_min", "grad_norm")
        c.within(0, 1, "gamma", "gae_lambda")
        c.at_least(0, "critic_coef", "entropy_coef", "bounds_loss_coef")
        if self.lr_max < self.lr_min:
            c.fail("lr_max", f">= ppo.lr_min ({self.lr_min:g})", self.lr_max)
        c.at_least(1, "mini_epochs", "minibatch_size", "horizon")
        c.at_most(10_000, "mini_epochs")
        resolve_options(self, "network", "network_options", NETWORKS)


@dataclass(frozen=True)
class TrainConfig:
    """How long one creature is trained and how its fitness is measured."""

    total_steps: int = 1_000_000
    """Env steps of training per creature (the paper's 30M is the `paper` preset; DARLEI's code
    ran 26.3M)."""
    fitness_window: int = 100_000
    """Fitness is the mean reward over this many final env steps of training."""
    device: str = "auto"
    """Torch device for the policy: 'auto', 'cpu', 'cuda' or 'cuda:N'."""
    torch_threads: int = 0
    """Torch intra-op threads (0: one per core)."""
    fitness: str = "mean_reward"
    """The agent's fitness (the tournament key; darlei.registry.FITNESS, darlei/rl/fitness.py):
    'mean_reward' (the paper's: mean reward per env step over the fitness window),
    'mean_return' (mean return of the last 100 episodes), 'forward_speed' (m/s towards the
    target over the window), 'eval_return' / 'eval_speed' (of the deterministic evaluation
    after training; needs eval_episodes), or a plugin's measure."""
    fitness_options: Any = None
    """The selected measure's own config, written `train.<measure>.<knob>`; None for a measure
    without knobs (all of darlei's)."""
    eval_episodes: int = 0
    """Episodes of the deterministic policy (mean action) from fresh resets after training,
    stored per agent (0: no evaluation)."""
    inherited_steps: int = 0
    """Env steps of training for a creature that starts from its parent's policy
    (evolution.inherit = parent; a warm start needs fewer); 0: the same as total_steps."""
    zero_shot_steps: int = 0
    """Env steps the starting policy acts (sampling its actions, as in training) before the
    first update, to measure its zero-shot fitness on the body (TrainResult.zero_shot_fitness);
    not counted in total_steps. 0: none. A brain run sets it from evolution.brain_zero_shot_steps."""

    def __post_init__(self) -> None:
        c = Checks(self, "train")
        c.at_least(1, "total_steps", "fitness_window")
        c.at_least(0, "torch_threads", "eval_episodes", "inherited_steps", "zero_shot_steps")
        c.at_most(MAX_STEPS, "total_steps", "fitness_window", "inherited_steps",
                  "zero_shot_steps")
        c.at_most(1_000_000, "eval_episodes")
        c.at_most(4096, "torch_threads")
        c.matches("device", DEVICE_PATTERN, "auto, cpu, cuda or cuda:N")
        measure = resolve_options(self, "fitness", "fitness_options", FITNESS)
        if measure.info.get("needs_eval") and self.eval_episodes < 1:
            plain = ", ".join(e.name for e in FITNESS if not e.info.get("needs_eval"))
            raise ConfigError(f"train.fitness: {self.fitness!r} measures the deterministic "
                              "evaluation, and train.eval_episodes is 0: set it > 0, or pick a "
                              f"measure of the training ({plain})")


@dataclass(frozen=True)
class EvolutionConfig:
    """Asynchronous tournament evolution over an aging window (docs/evolution.md)."""

    population: int = 10
    """P: creatures in the initial population (the paper's 100 is the `paper` preset)."""
    tournaments_per_generation: int = 5
    """T: children per generation; the aging window slides by T."""
    generations: int = 3
    """Generations after the initial population: P + T x generations agents in all."""
    participants: int = 4
    """Agents drawn (uniformly, with replacement) for each tournament."""
    workers: int = 2
    """Concurrent trainings (worker processes) on the CPU."""
    gpus: tuple[int, ...] = ()
    """GPU indices to place workers on, round-robin (empty: CPU)."""
    workers_per_gpu: int = 1
    """Workers per GPU when gpus is set."""
    max_retries: int = 2
    """Retries of a training whose worker died or raised, before the agent is marked failed."""
    job_timeout_s: float = 0.0
    """A training running longer than this (s) is killed and retried (0: no limit)."""
    selection: str = "aging_tournament"
    """How a child's parent is chosen (darlei.registry.SELECTIONS; docs/evolution.md): the
    paper's tournament, one that keeps diversity, random_search (no parent: a fresh random
    creature), or a plugin's strategy."""
    selection_options: Any = None
    """The selected strategy's own config (darlei/evolution/strategies.py), written
    `evolution.<strategy>.<knob>` (`evolution.fitness_sharing.radius=2`); None for a strategy
    without knobs."""
    finalist_seeds: int = 1
    """Trainings that decide a close tournament's winner (1: the paper's one training): with
    N > 1 the winner of an aging tournament whose lead over the runner-up is below
    `finalist_margin` is trained N - 1 more times, each with a seed of its own, before it
    reproduces, and the tournament is decided again on its mean fitness (docs/evolution.md)."""
    finalist_margin: float = 0.25
    """finalist_seeds > 1: a tournament is close when the winner leads by less than this
    (fitness units; about one training's seed spread at the demo, docs/evolution.md)."""
    inherit: str = "none"
    """What a child starts from (INHERIT_MODES; docs/evolution.md): 'none', a fresh policy (the
    paper's), or 'parent', its parent's trained policy mapped onto its body (and then trains
    for train.inherited_steps)."""

    brain: str = "none"
    """A population brain (BRAIN_MODES; docs/brain.md): 'none', every child's policy is its own,
    or 'shared', one policy of a body-agnostic network (ppo.network=limbs) kept by the run:
    every agent starts from its current version and what it learned flows back into it."""
    brain_rate: float = 0.5
    """How far a finished training moves the brain: brain += rate x (trained - started from)."""
    brain_exploration: str = "fresh"
    """How the brain keeps its exploration noise (BRAIN_EXPLORATION): 'fresh' never steps it,
    so every child starts exploring as from scratch; 'merged' (the first brain runs') steps it
    like every weight, so it shrinks with every child's training (sigma 1 -> 0.16 after 50
    merges, 0.01-0.04 after 600) and the children stop learning (docs/brain.md)."""
    brain_zero_shot_steps: int = 8192
    """Env steps each agent's starting brain acts on its body before fine-tuning, to record
    its zero-shot fitness (0: not measured)."""
    brain_held_out: int = 5
    """Random bodies, never trained, that the brain is probed on (zero-shot) over the run."""
    brain_probe_every: int = 50
    """Brain versions between two probes on the held-out bodies (version 0 and the last one
    are probed too)."""

    def __post_init__(self) -> None:
        c = Checks(self, "evolution")
        c.at_least(1, "population", "tournaments_per_generation", "participants", "workers",
                   "workers_per_gpu")
        c.at_least(0, "generations", "max_retries", "job_timeout_s")
        c.at_most(100_000, "population", "tournaments_per_generation", "generations")
        c.at_most(10_000, "workers", "participants")
        c.at_most(1000, "workers_per_gpu", "max_retries")
        c.at_most(30 * 86_400, "job_timeout_s")
        c.each_at_least(0, "gpus")
        c.distinct("gpus")
        resolve_options(self, "selection", "selection_options", SELECTIONS)
        c.at_least(1, "finalist_seeds")
        c.at_most(1000, "finalist_seeds")
        c.at_least(0, "finalist_margin")
        if self.finalist_seeds > 1 and self.selection != "aging_tournament":
            c.fail("finalist_seeds", "1 unless evolution.selection is aging_tournament (only a "
                   "tournament has a runner-up to be close to)", self.finalist_seeds)
        c.one_of("inherit", INHERIT_MODES)
        c.one_of("brain", BRAIN_MODES)
        c.one_of("brain_exploration", BRAIN_EXPLORATION)
        c.positive("brain_rate")
        c.at_most(1, "brain_rate")
        c.at_least(0, "brain_zero_shot_steps", "brain_held_out")
        c.at_least(1, "brain_probe_every")
        c.at_most(MAX_STEPS, "brain_zero_shot_steps")
        c.at_most(10_000, "brain_held_out")
        if self.brain == "shared" and self.finalist_seeds > 1:
            c.fail("finalist_seeds", "1 while evolution.brain is shared (a finalist's extra "
                   "trainings would not start from the brain)", self.finalist_seeds)
        if self.brain == "shared" and self.inherit != "none":
            c.fail("inherit", "'none' while evolution.brain is shared (every child starts from "
                   "the brain)", self.inherit)
        if self.inherit == "parent" and self.selection == "random_search":
            c.fail("inherit", "'none' while evolution.selection is random_search (its children "
                   "have no parent to inherit from)", self.inherit)


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines a run; stored with the run so it can be reproduced.

    `RunConfig()` is the `demo` preset (DEFAULT_PRESET in presets.py).
    """

    seed: int = 0
    """Root seed of every random draw of the run (>= 0)."""
    morphology: MorphologyConfig = field(default_factory=MorphologyConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    evolution: EvolutionConfig = field(default_factory=EvolutionConfig)

    def __post_init__(self) -> None:
        c = Checks(self, "")
        c.at_least(0, "seed")
        if self.evolution.brain == "shared" and \
                not NETWORKS.get(self.ppo.network).info.get("body_agnostic"):
            c.fail("evolution.brain", "'none' unless ppo.network is one whose weights fit every "
                   "body (ppo.network=limbs)", self.evolution.brain)

    def training_task(self) -> TaskConfig:
        """The task section as a training builds its task: a world's `terrain_seed` of -1 is
        the run's `seed` (the training's own seed only decides resets, noise and goals)."""
        opts = self.task.world_options
        if getattr(opts, "terrain_seed", 0) >= 0:
            return self.task
        return dataclasses.replace(
            self.task, world_options=dataclasses.replace(opts, terrain_seed=self.seed))


@dataclass(frozen=True)
class Extension:
    """A section field that names a registry entry, and the field that holds its config."""

    name_field: str
    options_field: str
    registry: Any


EXTENSIONS: dict[type, Extension] = {
    TaskConfig: Extension("world", "world_options", WORLDS),
    TrainConfig: Extension("fitness", "fitness_options", FITNESS),
    EvolutionConfig: Extension("selection", "selection_options", SELECTIONS),
    PPOConfig: Extension("network", "network_options", NETWORKS),
}
"""The sections whose chosen extension brings its own config, written `<section>.<name>.<knob>`
(overrides.py reads and writes them)."""

LEGACY_KNOBS: dict[type, dict[str, str]] = {
    TaskConfig: {k: k for k in (
        "terrain_instances", "terrain_seed", "terrain_length", "terrain_width",
        "terrain_start_flat", "terrain_types", "edge_margin", "height_map_extent",
        "height_map_resolution")},
    EvolutionConfig: {"sharing_radius": "fitness_sharing.radius",
                      "species_threshold": "speciation.threshold",
                      "min_species_size": "speciation.min_size",
                      "novelty_weight": "novelty.weight", "novelty_k": "novelty.k"},
}
"""Fields of sections written before extensions had their own configs -> where they live now
(`<entry>.<knob>`, or a knob of whichever world is selected): stores and checkpoints of earlier
versions still read (overrides.py moves them; knobs of an entry not selected are dropped, as
they had no effect)."""

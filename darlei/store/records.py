"""The record of one agent in a run's population store, shared by the engine and the analysis.

The store (`darlei.store.db`) reads and writes these; analysis code works on lists of them and
never touches SQL, so figures can be tested on populations built by hand.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from darlei.contracts.result import TrainResult
from darlei.errors import RunError

STATUSES = ("pending", "running", "done", "failed")


@dataclass(frozen=True)
class AgentRecord:
    """One creature of a run: its genome, lineage, training figures and bookkeeping."""

    id: str
    """Unique id within the run (also the genome's id)."""
    created: int
    """Creation sequence number (0, 1, 2, ... in the order the engine made agents)."""
    generation: int
    """0 for the initial population; a child made while the window's generation was G is G + 1."""
    parent_id: str | None
    """The tournament winner this agent was mutated from (None for the initial population)."""
    mutation: str | None
    """Name of the mutation operator that made it from its parent."""
    genome_json: str
    """The genome, as `Genome.to_json()` wrote it."""
    status: str
    """One of STATUSES."""
    order: int | None = None
    """Completion order among finished ('done') agents, 0-based: the age used by the window."""
    fitness: float | None = None
    """The selection criterion: the measure train.fitness names (the paper's mean reward)."""
    mean_return: float | None = None
    """Mean undiscounted episode return at the end of training."""
    mean_episode_length: float | None = None
    """Mean episode length (control steps) at the end of training."""
    forward_speed: float | None = None
    """Mean speed towards the target (m/s) over the fitness window."""
    env_steps: int | None = None
    """Env steps of training."""
    train_wall_s: float | None = None
    """Wall time of the training (s)."""
    failure: str | None = None
    """Why the agent failed (status 'failed'), one line."""
    inherited_from: str | None = None
    """The agent whose trained policy its training started from (evolution.inherit = parent);
    None: trained from scratch (always with inherit = none; with parent, an agent of the initial
    population or a child whose parent left no readable checkpoint). Set when it is done."""
    attempts: int = 0
    """Trainings started for this agent (retries and re-queued ones included)."""
    failed_attempts: int = 0
    """Trainings that crashed, lost their worker or ran past the time limit (spend a retry)."""
    lost_attempts: int = 0
    """Trainings lost because the engine died or was interrupted (re-queued; spend no retry)."""
    worker: str | None = None
    """Worker that trained it (e.g. 'cpu:1', 'cuda:0/2')."""
    created_at: float | None = None
    """Unix time of creation."""
    started_at: float | None = None
    """Unix time the (last) training started."""
    finished_at: float | None = None
    """Unix time the agent was done or failed."""
    env_steps_per_s: float | None = None
    """Training throughput (env steps per second of wall time)."""
    sim_fraction: float | None = None
    """Fraction of the training's wall time spent in physics."""
    learn_fraction: float | None = None
    """Fraction of the training's wall time spent in PPO updates."""
    unstable_resets: int | None = None
    """Worlds reset during training because the simulation blew up."""
    mean_reward: float | None = None
    """The paper's fitness: mean reward per env step over the fitness window."""
    eval_return: float | None = None
    """Mean return of the deterministic evaluation after training (train.eval_episodes)."""
    eval_episode_length: float | None = None
    """Mean episode length of that evaluation."""
    eval_speed: float | None = None
    """Mean speed towards the target (m/s) in that evaluation."""
    precision: str | None = None
    """What the PPO update's trunk computed in (TrainResult.precision: float32, bfloat16 or
    float16); None in runs stored before it was recorded (float32 then)."""
    processor: str | None = None
    """The chip it trained on (TrainResult.processor: CPU model or GPU name); the same seed
    gives the same fitness only on the same kind and precision. None in runs stored before it
    was recorded."""
    behaviour: str | None = None
    """Behaviour descriptor, JSON text of 11 numbers (darlei/rl/behaviour.py): the foot contact
    frequencies, most used first, padded to 10, then the torso displacement per episode (m)."""


RESULT_FIELDS = {
    "fitness": "fitness", "mean_return": "mean_return",
    "mean_episode_length": "mean_episode_length", "forward_speed": "forward_speed",
    "env_steps": "env_steps", "wall_s": "train_wall_s", "env_steps_per_s": "env_steps_per_s",
    "sim_fraction": "sim_fraction", "learn_fraction": "learn_fraction",
    "unstable_resets": "unstable_resets", "mean_reward": "mean_reward",
    "inherited_from": "inherited_from",
    "eval_return": "eval_return", "eval_episode_length": "eval_episode_length",
    "eval_speed": "eval_speed", "precision": "precision", "processor": "processor",
    "behaviour": "behaviour",
}
"""TrainResult field -> AgentRecord field: what a finished training adds to its agent."""


def result_fields(result: TrainResult) -> dict[str, Any]:
    """The AgentRecord fields of a finished training (non-finite numbers as None)."""
    data = result.to_dict()
    return {field: data[key] for key, field in RESULT_FIELDS.items()}


def lineage_of(index: Mapping[str, AgentRecord], agent_id: str) -> list[str]:
    """Ids from the initial ancestor down to `agent_id` (inclusive), following parent_id.

    A parent missing from `index` ends the chain there; RunError for an unknown `agent_id` or a
    lineage that loops (possible only in a corrupted store).
    """
    if agent_id not in index:
        raise RunError(f"no agent {agent_id!r} in the population")
    chain = [agent_id]
    seen = {agent_id}
    parent = index[agent_id].parent_id
    while parent is not None and parent in index:
        if parent in seen:
            raise RunError(f"the lineage of agent {agent_id!r} loops through {parent!r}")
        chain.append(parent)
        seen.add(parent)
        parent = index[parent].parent_id
    chain.reverse()
    return chain


def hardware(records: Sequence[AgentRecord]) -> list[dict[str, Any]]:
    """Agents done per chip and precision they trained on: a run's fitness is reproducible
    only on the same CPU kind (or GPU) and precision, so a run that mixes them says so."""
    out: dict[tuple[str, str], int] = {}
    for r in records:
        if r.status == "done":
            key = (r.processor or "not recorded", r.precision or "float32")
            out[key] = out.get(key, 0) + 1
    return [{"processor": p, "precision": q, "done": n} for (p, q), n in sorted(out.items())]


def hardware_line(rows: Sequence[Mapping[str, Any]]) -> str:
    """'AMD EPYC, float32 (12 agents); ...' for `status` and the report."""
    return "; ".join(f"{h['processor']}, {h['precision']} ({h['done']} agents)" for h in rows)

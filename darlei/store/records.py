"""The record of one agent in a run's population store, shared by the engine and the analysis.

The store (`darlei.store.db`) reads and writes these; analysis code works on lists of them and
never touches SQL, so figures can be tested on populations built by hand.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from darlei.contracts.result import TrainResult
from darlei.errors import RunError
from darlei.io import finite

STATUSES = ("pending", "running", "done", "failed")


@dataclass(frozen=True)
class AgentRecord:
    """One creature of a run: its genome, lineage and bookkeeping, and the result of its
    training (`result`, the `TrainResult` the training returned, its curve aside)."""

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
    failure: str | None = None
    """Why the agent failed (status 'failed'), one line."""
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
    result: TrainResult | None = None
    """Its finished training (None until one finished): fitness, speed, throughput, precision,
    chip, behaviour descriptor... (darlei/contracts/result.py); the learning curve is in the
    agent's curve.json, not in the store. In runs stored before a field was recorded it holds
    that field's default (precision float32, processor None)."""

    @property
    def fitness(self) -> float | None:
        """The selection criterion, the measure train.fitness names (the paper's mean reward);
        None before a training finished or when it was not a finite number."""
        return finite(float(self.result.fitness)) if self.result is not None else None

    @property
    def env_steps(self) -> int | None:
        """Env steps of its finished training."""
        return self.result.env_steps if self.result is not None else None

    def measured(self, name: str) -> Any:
        """The field `name` of its result (`forward_speed`, `behaviour`, ...), None without one
        or where it is not a finite number."""
        if self.result is None:
            return None
        value = getattr(self.result, name)
        return finite(value) if isinstance(value, float) else value  # a curve stays a tuple


RESULT_COLUMNS: dict[str, str] = {
    f.name: ("train_wall_s" if f.name == "wall_s" else f.name)
    for f in dataclasses.fields(TrainResult) if f.name != "curve"}
"""TrainResult field -> the store's column: the one mapping between a result and its row (the
curve stays in curve.json; `wall_s` kept its first column name)."""


def result_columns(result: TrainResult | None) -> dict[str, Any]:
    """The row values of a finished training (non-finite numbers as None; all None without)."""
    if result is None:
        return dict.fromkeys(RESULT_COLUMNS.values())
    data = result.to_dict()
    return {column: data[key] for key, column in RESULT_COLUMNS.items()}


def record_columns(record: AgentRecord) -> dict[str, Any]:
    """Every column of a record's row: its own fields, then its result's (RESULT_COLUMNS)."""
    own = {f.name: getattr(record, f.name) for f in dataclasses.fields(record)
           if f.name != "result"}
    return {**own, **result_columns(record.result)}


def result_from_columns(row: Mapping[str, Any]) -> TrainResult | None:
    """The TrainResult of a row (None when no training finished: no env_steps); a column a
    store of an earlier version lacks, or NULL, takes the field's default (NaN for numbers)."""
    if row.get("env_steps") is None:
        return None
    values: dict[str, Any] = {}
    for f in dataclasses.fields(TrainResult):
        column = RESULT_COLUMNS.get(f.name)
        value = row.get(column) if column is not None else None
        if value is None:
            if f.default is not dataclasses.MISSING:
                continue
            value = 0 if f.type == "int" else math.nan
        values[f.name] = value
    if "other_fraction" not in row or row.get("other_fraction") is None:
        sim, learn = values["sim_fraction"], values["learn_fraction"]
        values["other_fraction"] = max(0.0, 1.0 - sim - learn) \
            if math.isfinite(sim) and math.isfinite(learn) else math.nan
    values["interrupted"] = bool(values.get("interrupted", False))
    return TrainResult(**values)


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
            res = r.result
            key = ((res.processor if res else None) or "not recorded",
                   (res.precision if res else None) or "float32")
            out[key] = out.get(key, 0) + 1
    return [{"processor": p, "precision": q, "done": n} for (p, q), n in sorted(out.items())]


def hardware_line(rows: Sequence[Mapping[str, Any]]) -> str:
    """'AMD EPYC, float32 (12 agents); ...' for `status` and the report."""
    return "; ".join(f"{h['processor']}, {h['precision']} ({h['done']} agents)" for h in rows)

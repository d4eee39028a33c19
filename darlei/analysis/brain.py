"""The population brain of a run, as tables: what `darlei report`, `darlei compare` and
`open_run` show of a brain run (evolution.brain=shared, docs/brain.md).

- per agent: the brain version it started from, its zero-shot fitness (the brain on its body
  before fine-tuning) and its fitness after;
- per probed version: the brain's zero-shot fitness on the run's held-out bodies (random
  creatures that never train), against the env steps that had flowed into it.

Nothing here reads anything but the store's records, versions and probes.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from darlei.store.brains import BrainProbe, BrainVersion
from darlei.store.records import AgentRecord


@dataclass(frozen=True)
class ProbePoint:
    """The brain's zero-shot fitness on the held-out bodies at one version."""

    version: int
    env_steps: int
    """Env steps of every training merged into this version."""
    merged: int
    """Trainings merged into it (its number among the good versions)."""
    mean: float
    """Mean over the held-out bodies probed."""
    low: float
    high: float
    bodies: int
    """Held-out bodies with a finished probe."""


def probe_curve(versions: Sequence[BrainVersion], probes: Sequence[BrainProbe]) -> list[ProbePoint]:
    """One point per probed version, oldest first (versions without a finished probe left out)."""
    by_version = {v.version: v for v in versions}
    out = []
    for version in sorted({p.version for p in probes}):
        got = [float(p.fitness) for p in probes if p.version == version and p.status == "done"
               and p.fitness is not None and math.isfinite(p.fitness)]
        v = by_version.get(version)
        if not got or v is None:
            continue
        merged = sum(1 for o in versions if o.version <= version and o.agent_id is not None)
        out.append(ProbePoint(version, v.env_steps, merged, statistics.fmean(got), min(got),
                              max(got), len(got)))
    return out


@dataclass(frozen=True)
class StartRow:
    """One agent of a brain run: where it started and where it got."""

    id: str
    created: int
    generation: int
    brain_version: int
    zero_shot: float | None
    fitness: float | None


def start_rows(records: Sequence[AgentRecord]) -> list[StartRow]:
    """The agents that started from the brain, in creation order."""
    return [StartRow(r.id, r.created, r.generation, int(r.result.brain_version),
                     r.measured("zero_shot_fitness"), r.fitness)
            for r in records if r.result is not None and r.result.brain_version is not None]


@dataclass(frozen=True)
class GenerationStart:
    """Per generation: the mean zero-shot fitness of its agents and their fitness after."""

    generation: int
    agents: int
    zero_shot: float
    fitness: float


def by_generation(rows: Sequence[StartRow]) -> list[GenerationStart]:
    """Means per generation over agents with both figures."""
    out = []
    for g in sorted({r.generation for r in rows}):
        both = [r for r in rows if r.generation == g and r.zero_shot is not None
                and r.fitness is not None]
        if both:
            out.append(GenerationStart(g, len(both), statistics.fmean(r.zero_shot for r in both),
                                       statistics.fmean(r.fitness for r in both)))
    return out


def summary(records: Sequence[AgentRecord], versions: Sequence[BrainVersion],
            probes: Sequence[BrainProbe]) -> dict[str, float | int | None]:
    """The headline figures of a brain run (None: not measured)."""
    rows = start_rows(records)
    curve = probe_curve(versions, probes)
    zs = [r.zero_shot for r in rows if r.zero_shot is not None]
    fit = [r.fitness for r in rows if r.fitness is not None]
    good = [v for v in versions if v.status == "ok"]
    return {
        "versions": len(versions), "damaged": sum(v.status != "ok" for v in versions),
        "agents": len(rows),
        "mean_zero_shot": statistics.fmean(zs) if zs else None,
        "mean_fitness": statistics.fmean(fit) if fit else None,
        "first_probe": curve[0].mean if curve else None,
        "last_probe": curve[-1].mean if curve else None,
        "last_probe_version": curve[-1].version if curve else None,
        "env_steps": good[-1].env_steps if good else None,
    }

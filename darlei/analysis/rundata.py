"""What the report reads from a run directory, and the run's state in one line."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from darlei import config as cfg
from darlei.store import brains, evaluations, retrains
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.brains import BrainProbe, BrainVersion
from darlei.store.evaluations import Evaluation
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain


@dataclass(frozen=True)
class RunData:
    """A run as the store holds it, read once."""

    layout: RunLayout
    """Where the run's files are."""
    config: cfg.RunConfig
    """The config the run was started with."""
    records: list[AgentRecord]
    """Every agent, in creation order."""
    created_at: float | None
    """When the store was created (Unix time)."""
    engine_running: bool
    """An engine holds the run's lock now."""
    retrains: list[Retrain] = field(default_factory=list)
    """Retrainings of chosen agents with other seeds (`darlei noise`), if any."""
    evaluations: list[Evaluation] = field(default_factory=list)
    """Trainings of chosen agents on evaluation tasks (`darlei evaluate`), if any."""
    held_by: str | None = None
    """The command holding the run's lock ('darlei noise (pid 4242)'), when one does."""
    brain_versions: list[BrainVersion] = field(default_factory=list)
    """The population brain's versions (evolution.brain=shared), if any."""
    brain_probes: list[BrainProbe] = field(default_factory=list)
    """The brain's zero-shot probes on the run's held-out bodies, if any."""


def read_run(run_dir: Path) -> RunData:
    """The run's config and agents, read through the store without writing to it."""
    from darlei.store.db import Store

    layout = RunLayout(run_dir)
    with Store.open(layout.run_dir, readonly=True) as store:
        holder = EngineLock(layout).holder()
        return RunData(layout, store.config(), store.agents(), store.created_at(),
                       holder is not None, retrains.read(store), evaluations.read(store),
                       held_by=holder, brain_versions=brains.versions(store),
                       brain_probes=brains.probes(store))


def status_line(run: RunData) -> str:
    """'finished', 'running' or 'stopped (crashed or interrupted)' with the agent counts."""
    counts = {s: sum(r.status == s for r in run.records)
              for s in ("done", "failed", "pending", "running")}
    total = run.config.evolution.population + (run.config.evolution.tournaments_per_generation
                                               * run.config.evolution.generations)
    if run.engine_running:
        state = f"running ({run.held_by})" if run.held_by else "running"
    elif counts["done"] + counts["failed"] >= total and not (counts["pending"] or counts["running"]):
        state = "finished"
    else:
        state = "stopped before the end (crashed or interrupted; resumable)"
    parts = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    return f"{state}: {len(run.records)} of {total} agents ({parts or 'none yet'}); reported {when}"

"""A finished (or running) run as plain records: what `darlei.open_run` gives a script.

It reads the store without writing to it (a running engine goes on), once, when opened;
`refresh()` reads it again. Every figure a training measured is in each agent's `result`; the
plain rows of `measures()` flatten them for a table, and `dataframe()` makes that table a
pandas DataFrame when pandas is installed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from darlei import config as cfg
from darlei.analysis.rundata import RunData, read_run, status_line
from darlei.contracts.result import TrainResult
from darlei.errors import ConfigError, RunError
from darlei.store.records import AgentRecord, lineage_of

_FIGURES = [f.name for f in fields(TrainResult) if f.name not in ("curve", "checkpoint")]


@dataclass
class Run:
    """One run directory: its config, its agents and their results, lineage and curves."""

    data: RunData
    """What was read (records, retrainings, evaluations, the lock's holder)."""

    @property
    def run_dir(self) -> Path:
        return self.data.layout.run_dir

    @property
    def config(self) -> cfg.RunConfig:
        """The config the run was started with."""
        return self.data.config

    @property
    def agents(self) -> list[AgentRecord]:
        """Every agent, in creation order."""
        return list(self.data.records)

    def agent(self, agent_id: str) -> AgentRecord:
        """The agent `agent_id`; RunError when the run has none."""
        for r in self.data.records:
            if r.id == agent_id:
                return r
        raise RunError(f"no agent {agent_id!r} in {self.run_dir}")

    def status(self) -> str:
        """'finished', 'running (darlei evolve (pid N))' or 'stopped ...', with the counts."""
        return status_line(self.data)

    def best(self, k: int = 1) -> list[AgentRecord]:
        """The k done agents of the highest fitness (ties: the older first)."""
        done = [r for r in self.data.records if r.status == "done" and r.fitness is not None]
        return sorted(done, key=lambda r: (-r.fitness, r.created))[:max(k, 0)]

    def lineage(self, agent_id: str) -> list[AgentRecord]:
        """The agents from the initial ancestor down to `agent_id`."""
        index = {r.id: r for r in self.data.records}
        return [index[i] for i in lineage_of(index, agent_id)]

    def curve(self, agent_id: str) -> list[dict[str, float]]:
        """The learning curve of an agent's training: one record per update (env_steps,
        fitness, mean_return, ...), read from its curve.json; empty when it has none."""
        self.agent(agent_id)
        path = self.data.layout.agent_dir(agent_id) / "curve.json"
        try:
            rows = json.loads(path.read_text())
        except FileNotFoundError:
            return []
        except (OSError, ValueError) as e:
            raise RunError(f"{path} is unreadable: {e}") from None
        return [{k: math.nan if v is None else v for k, v in row.items()} for row in rows]

    def measures(self) -> list[dict[str, Any]]:
        """One plain row per agent: id, created, generation, parent_id, mutation, status,
        order, then every figure of its result (None where it has none)."""
        out = []
        for r in self.data.records:
            row: dict[str, Any] = {"id": r.id, "created": r.created, "generation": r.generation,
                                   "parent_id": r.parent_id, "mutation": r.mutation,
                                   "status": r.status, "order": r.order}
            row.update({name: r.measured(name) for name in _FIGURES})
            out.append(row)
        return out

    def brain_curve(self) -> list[dict[str, Any]]:
        """A brain run's zero-shot fitness on its held-out bodies, one row per probed version:
        version, env_steps merged into it, merged trainings, mean, low, high, bodies (empty for
        a run without a brain; each agent's own zero-shot fitness is in `measures()`)."""
        from dataclasses import asdict

        from darlei.analysis.brain import probe_curve

        return [asdict(p) for p in probe_curve(self.data.brain_versions, self.data.brain_probes)]

    def dataframe(self) -> Any:
        """`measures()` as a pandas DataFrame indexed by agent id (pandas is part of darlei's
        install; the error is for an install that lost it)."""
        try:
            import pandas as pd
        except ImportError:
            raise ConfigError("Run.dataframe needs pandas: pip install pandas") from None
        return pd.DataFrame(self.measures()).set_index("id")

    def refresh(self) -> Run:
        """The run read again (a running engine has moved on)."""
        return open_run(self.run_dir)


def open_run(run_dir: str | Path) -> Run:
    """The run in `run_dir`, read without writing to it; RunError when it holds none."""
    return Run(read_run(Path(run_dir)))

"""A run as one small committed file: its agents and retrainings, without checkpoints or curves.

A run directory is tens of MB (checkpoints, TensorBoard logs) and lives on one machine; the
figures of the docs must outlive it. `write_run_table` keeps what every analysis of
`darlei.analysis` reads (each agent's lineage, mutation, status, completion order, times,
genome and training result, the store's retrainings and the run's config) as gzip'd JSON, a few
hundred KB for a 600-agent run; `read_run_table` gives back the typed records, so a later
session recomputes any table from the file alone.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from darlei import config as cfg
from darlei.analysis.rundata import RunData
from darlei.contracts.result import TrainResult
from darlei.errors import RunError
from darlei.io import finite, write_atomic
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain

FORMAT = "darlei.run-table/1"
_DROPPED = ("curve", "checkpoint")
"""Result fields left out: the curve is per update (the bulk of a run), the checkpoint a path."""


@dataclass(frozen=True)
class RunTable:
    """A run as its exported file holds it."""

    name: str
    """The run's name (its directory's, unless told otherwise)."""
    config: cfg.RunConfig
    """The config the run was started with (its seed inside)."""
    records: list[AgentRecord]
    """Every agent, in creation order (results without their curve and checkpoint)."""
    retrains: list[Retrain]
    """Every retraining the store held."""


def _agent(r: AgentRecord) -> dict[str, Any]:
    own = {f.name: getattr(r, f.name) for f in dataclasses.fields(r)
           if f.name not in ("result", "genome_json")}
    # the genome without its indentation: a third of the size, the same JSON
    own["genome_json"] = json.dumps(json.loads(r.genome_json), separators=(",", ":")) \
        if r.genome_json else r.genome_json
    result = None
    if r.result is not None:
        result = {k: v for k, v in r.result.to_dict().items() if k not in _DROPPED}
    return {**own, "result": result}


def run_table(run: RunData, name: str | None = None) -> dict[str, Any]:
    """The plain (JSON-safe) content of a run's exported file."""
    return finite({"format": FORMAT, "name": name or run.layout.run_dir.name,
                   "config": cfg.to_dict(run.config),
                   "agents": [_agent(r) for r in run.records],
                   "retrains": [dataclasses.asdict(r) for r in run.retrains]})


def write_run_table(run: RunData, path: Path, name: str | None = None) -> Path:
    """Write the run's file (gzip'd JSON, the same bytes for the same run); its path."""
    data = json.dumps(run_table(run, name), separators=(",", ":"), sort_keys=True).encode()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, lambda tmp: tmp.write_bytes(gzip.compress(data, mtime=0)))


def read_run_table(path: Path) -> RunTable:
    """The run a `write_run_table` file holds; RunError for a file that is not one."""
    try:
        data = json.loads(gzip.decompress(Path(path).read_bytes()))
    except (OSError, EOFError, ValueError) as e:
        raise RunError(f"{path} is not a readable run table: {e}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise RunError(f"{path} is not a run table ({FORMAT})")
    records = []
    for a in data["agents"]:
        result = a.pop("result")
        if result is not None:
            result = TrainResult.from_dict({**result, "curve": [], "checkpoint": None})
        records.append(AgentRecord(**a, result=result))
    return RunTable(name=data["name"], config=cfg.from_stored(data["config"]), records=records,
                    retrains=[Retrain(**r) for r in data["retrains"]])

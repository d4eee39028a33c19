"""A summary of a run read from its store: counts, generation, best agents and their lineage.

`darlei status` prints it; it works on a running run (the store is opened read-only, which WAL
allows while the engine writes) and on a finished one. It first runs SQLite's integrity check
(`store/health.py`, milliseconds for a run's store): a damaged store is reported with the table
that is damaged, how many of its rows still read, and how to recover them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from darlei.evolution import selection
from darlei.store import brains, health
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.db import Store
from darlei.store.records import AgentRecord, hardware, lineage_of


def summarize(run_dir: Path, top: int = 5) -> dict[str, Any]:
    """Everything `darlei status` shows, as plain data (the --json output)."""
    layout = Store.require(run_dir, new=False)
    state = health.check(layout.db)
    if not state.ok:
        raise state.error(run_dir)
    with Store.open(run_dir, readonly=True) as store, store.snapshot():
        config = store.config()
        records = store.agents()
        counts = store.counts()
        created_at = store.created_at()
        live = store.live()
        versions, probes = brains.versions(store), brains.probes(store)
    holder = EngineLock(RunLayout(run_dir)).holder()
    running = holder is not None
    slots = int(live["max_slots"]) if "max_slots" in live else None
    return summarize_records(records, counts, config.evolution, created_at, top=top,
                             slots=slots) | {
        "run_dir": str(run_dir), "seed": config.seed, "engine_running": running,
        "held_by": holder,
        "slots_now": int(live["slots"]) if running and "slots" in live else None,
        "nodes": nodes(records), "hardware": hardware(records),
        "brain": brain_status(versions, probes),
    }


def brain_status(versions: Sequence[brains.BrainVersion], probes: Sequence[brains.BrainProbe]
                 ) -> dict[str, Any] | None:
    """A brain run's brain in brief: versions, the last good one, its env steps, and the mean
    zero-shot fitness on the held-out bodies at the last version probed; None without one."""
    if not versions:
        return None
    good = [v for v in versions if v.status == "ok"]
    done = [p for p in probes if p.status == "done" and p.fitness is not None]
    last = max((p.version for p in done), default=None)
    at = [p.fitness for p in done if p.version == last]
    return {"versions": len(versions), "damaged": len(versions) - len(good),
            "current": good[-1].version if good else None,
            "env_steps": good[-1].env_steps if good else None, "probed_version": last,
            "held_out_zero_shot": sum(at) / len(at) if at else None}


def node_of(worker: str | None) -> str:
    """Where a worker ran: the Ray node of 'ray:<ip>/<id>', else 'this machine'."""
    if worker and worker.startswith("ray:"):
        return worker
    return "this machine" if worker else "-"


def nodes(records: Sequence[AgentRecord]) -> list[dict[str, Any]]:
    """Per node that trained agents: agents done and failed, mean training time."""
    out: dict[str, dict[str, Any]] = {}
    for r in records:
        if r.status not in ("done", "failed"):
            continue
        e = out.setdefault(node_of(r.worker), {"node": node_of(r.worker), "done": 0,
                                                "failed": 0, "train_s": []})
        e[r.status] += 1
        if r.status == "done" and r.measured("wall_s") is not None:
            e["train_s"].append(r.measured("wall_s"))
    return [{"node": e["node"], "done": e["done"], "failed": e["failed"],
             "mean_train_s": sum(e["train_s"]) / len(e["train_s"]) if e["train_s"] else None}
            for e in sorted(out.values(), key=lambda e: e["node"])]


def summarize_records(records: Sequence[AgentRecord], counts: Mapping[str, int], ev: Any,
                      created_at: float, top: int = 5, slots: int | None = None
                      ) -> dict[str, Any]:
    """The summary of a list of records (and their `Store.counts()`) under evolution config
    `ev`; `slots`: the most trainings the executor held at once (a cluster's, when known)."""
    workers = slots or _workers(ev)
    by_id = {r.id: r for r in records}
    g, win = selection.window(records, ev.population, ev.tournaments_per_generation)
    done = [r for r in records if r.status == "done" and r.fitness is not None
            and math.isfinite(r.fitness)]
    best = sorted(done, key=lambda r: -r.fitness)[:top]  # type: ignore[operator]
    per_gen: dict[int, dict[str, Any]] = {}
    for r in records:
        entry = per_gen.setdefault(r.generation, {"generation": r.generation, "agents": 0,
                                                  "done": 0, "failed": 0, "best_fitness": None})
        entry["agents"] += 1
        if r.status in ("done", "failed"):
            entry[r.status] += 1
        if r in done and (entry["best_fitness"] is None or r.fitness > entry["best_fitness"]):
            entry["best_fitness"] = r.fitness
    walls = [r.measured("wall_s") for r in done if r.measured("wall_s") is not None]
    finished = [r.finished_at for r in records
                if r.status in ("done", "failed") and r.finished_at is not None]
    span = (max(finished) - created_at) if finished else None
    n_fin = counts["done"] + counts["failed"]
    total = selection.total_agents(ev)
    return {
        "total": total,
        "counts": dict(counts),
        # children the engine has not made yet: counted in the total, not in the store
        "unborn": max(0, total - sum(counts.values())),
        "generation": g,
        "generations": ev.generations,
        "window": [r.id for r in win],
        "workers": workers,
        "mean_train_s": sum(walls) / len(walls) if walls else None,
        "wall_s": span,
        "wall_per_agent_per_worker_s": (span * workers / n_fin) if span and n_fin else None,
        "per_generation": [per_gen[k] for k in sorted(per_gen)],
        "best": [{"id": r.id, "fitness": r.fitness, "forward_speed": r.measured("forward_speed"),
                  "mean_return": r.measured("mean_return"), "generation": r.generation,
                  "mutation": r.mutation, "lineage": lineage_of(by_id, r.id)[::-1],
                  # its mutation depth: `generation` is the aging window's when it was made
                  "mutations": len(lineage_of(by_id, r.id)) - 1} for r in best],
        "failures": [{"id": r.id, "failure": r.failure} for r in records
                     if r.status == "failed"],
    }


def _workers(ev: Any) -> int:
    return len(ev.gpus) * ev.workers_per_gpu if ev.gpus else ev.workers

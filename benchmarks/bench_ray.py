"""The cost of Ray: one evolution through the local executor and through Ray, on this machine.

    python benchmarks/bench_ray.py [--preset demo] [--set k=v ...] [--seed 0] [--out FILE]

Runs the same config (same seed, same workers) twice in one process, one executor after the
other (`--order`), each into a fresh run directory, and reports:

- the wall time of each evolution, and Ray's against local (the goal: within 5 %); Ray's
  includes starting and stopping its local instance, as `darlei evolve --executor ray` does;
- Ray's overhead per training: submit to start (scheduling, sending the job, the Ray worker
  picking it up) and result to record (the files back to the head and written into the run
  directory by the engine), from the executor's timings and the files' modification times;
- the mean training time per agent under each executor, which tells the overhead apart from a
  change of training speed.

The full `demo` comparison takes about half an hour on 2 cores; `--preset smoke` runs in about a
minute and proves the script. Writes JSON (default benchmarks/results/bench_ray_<preset>.json).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from darlei import config as cfg
from darlei.evolution.engine import evolve, local_executor
from darlei.evolution.status import summarize
from darlei.execution.executors import Executor
from darlei.execution.ray_executor import RayExecutor, ray_executor
from darlei.store.artifacts import RunLayout
from darlei.store.db import Store


def run_once(kind: str, config: cfg.RunConfig, run_dir: Path) -> dict[str, Any]:
    """One evolution through `kind` ('local' or 'ray'): its wall time and what Ray measured."""
    held: dict[str, Any] = {}

    def make(c: cfg.RunConfig) -> Executor:
        t = time.perf_counter()
        ex = local_executor(c) if kind == "local" else ray_executor(c)
        held["ex"], held["start_s"] = ex, time.perf_counter() - t
        return ex

    t0 = time.perf_counter()
    snap = evolve(run_dir, config, make_executor=make)
    wall = time.perf_counter() - t0
    summary = summarize(run_dir)
    out: dict[str, Any] = {
        "executor": kind, "wall_s": wall, "executor_start_s": held["start_s"],
        "done": snap.done, "failed": snap.failed, "mean_train_s": summary["mean_train_s"],
        "wall_per_agent_per_worker_s": summary["wall_per_agent_per_worker_s"]}
    ex = held["ex"]
    if isinstance(ex, RayExecutor):
        out |= overheads(ex, run_dir)
    return out


def overheads(ex: RayExecutor, run_dir: Path) -> dict[str, Any]:
    """Ray's per-training costs, from its timings and the files the engine wrote."""
    layout = RunLayout(run_dir)
    with Store.open(run_dir, readonly=True) as store:
        done = {r.id for r in store.agents("done")}
        slots = int(store.live().get("slots", 0))
    to_start = [t.started_at - t.submitted_at for t in ex.timings]
    to_record = []
    for t in ex.timings:
        if t.agent_id not in done:
            continue
        files = [p for p in layout.agent_dir(t.agent_id).rglob("*")
                 if p.is_file() and p.name != "genome.json"]
        if files:
            to_record.append(max(p.stat().st_mtime for p in files) - t.finished_at)
    return {"trainings": len(ex.timings), "slots": slots,
            "threads_per_training": ex.threads_per_worker,
            "submit_to_start_s": describe(to_start), "result_to_record_s": describe(to_record)}


def describe(xs: list[float]) -> dict[str, float | None]:
    if not xs:
        return {"mean": None, "median": None, "max": None}
    return {"mean": statistics.fmean(xs), "median": statistics.median(xs), "max": max(xs)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="demo")
    ap.add_argument("--set", dest="sets", action="append", default=[],
                    help="a config override, e.g. evolution.workers=2 (repeatable)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--order", default="local,ray", help="which executor runs first")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    config = cfg.override(cfg.preset(args.preset), [f"seed={args.seed}", *args.sets])
    kinds = [k.strip() for k in args.order.split(",")]
    assert sorted(kinds) == ["local", "ray"], "--order names local and ray once each"
    runs = {}
    with tempfile.TemporaryDirectory(prefix="bench-ray-") as tmp:
        for kind in kinds:
            runs[kind] = run_once(kind, config, Path(tmp) / kind)
            print(f"{kind}: {runs[kind]['wall_s']:.1f} s wall, "
                  f"{runs[kind]['mean_train_s']:.1f} s of training per agent", flush=True)
    ray, local = runs["ray"], runs["local"]
    result = {
        "preset": args.preset, "sets": args.sets, "seed": args.seed, "order": kinds,
        "agents": local["done"] + local["failed"], "workers": config.evolution.workers,
        "steps_per_agent": config.train.total_steps, "local": local, "ray": ray,
        "ray_over_local": ray["wall_s"] / local["wall_s"],
        "ray_over_local_without_start": (ray["wall_s"] - ray["executor_start_s"])
        / (local["wall_s"] - local["executor_start_s"]),
    }
    start, record = ray["submit_to_start_s"], ray["result_to_record_s"]
    print(f"Ray / local wall time: {result['ray_over_local']:.3f} "
          f"({result['ray_over_local_without_start']:.3f} without Ray's "
          f"{ray['executor_start_s']:.1f} s start)")
    print(f"Ray per training: submit to start {start['median'] * 1e3:.0f} ms median "
          f"({start['max'] * 1e3:.0f} max), result to record {record['median'] * 1e3:.0f} ms "
          f"median ({record['max'] * 1e3:.0f} max), over {ray['trainings']} trainings")
    out = args.out or Path(__file__).parent / "results" / f"bench_ray_{args.preset}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

"""The population-brain experiment (issue #28): a brain run against an independent run.

Both runs are the `population` preset with the same seed, so the same initial bodies: the
independent one trains every agent from scratch with the paper's MLP (`runs/repeats/aging-sS`
of benchmarks/exp_repeats.py), the brain run starts every agent from its population brain
(`--set ppo.network=limbs --set evolution.brain=shared`, `runs/repeats/brain-sS`). `retrain`
then trains, resumably (each finished training is kept in --json at once, skipped on a rerun),
with seeds of their own (`derive_seed(seed, "exp_brain", ...)`), on 2 local workers:

- each run's 5 best bodies, 3 seeds each: the brain run's both from the brain version each
  started from (fine-tuning, its zero-shot fitness measured first) and from scratch with the
  MLP, the independent run's from scratch with the MLP, so the body's merit and the brain's are
  told apart;
- 20 held-out random bodies (never in either run): the final brain zero-shot, version 0 (an
  untrained policy) zero-shot, and each body trained from scratch with the MLP for the budget.

`report` prints the tables and the goals, and writes the figures the docs quote to
docs/data/brain/exp_brain.json (with the per-training figures, so the tables regenerate):

    python benchmarks/exp_brain.py retrain --brain runs/repeats/brain-s1 \\
        --independent runs/repeats/aging-s1 [--best 5] [--seeds 3] [--held-out 20] [--workers 2]
    python benchmarks/exp_brain.py report [--json benchmarks/results/exp_brain.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
from pathlib import Path

RESULTS = Path("benchmarks/results/exp_brain.json")
DATA = Path("docs/data/brain/exp_brain.json")
ZERO_SHOT_STEPS = 16_384
"""Env steps of each zero-shot measurement on a held-out body (two of the budget's windows)."""
EARLY = 25_000
"""The issue's 'within 25k steps': a brain child's fitness at the first update past it."""


def _load(path: Path) -> dict:
    if path.is_file():
        return json.loads(path.read_text())
    return {"experiment": "population_brain", "trainings": {}}


def _save(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def best_done(run_dir: Path, k: int) -> list:
    from darlei.store.db import Store

    with Store.open(run_dir, readonly=True) as store:
        done = [r for r in store.agents("done") if r.fitness is not None]
    return sorted(done, key=lambda r: (-r.fitness, r.created))[:k]


def plan(args: argparse.Namespace) -> tuple[list, dict]:
    """The trainings of the experiment: (name, job, what) triples, and the context."""
    from darlei import config as cfg
    from darlei.contracts.job import make_job
    from darlei.execution.batch import worker_config
    from darlei.morphology.mjcf import genome_xml, to_xml
    from darlei.morphology.sample import initial_pool
    from darlei.seeding import derive_seed
    from darlei.store import brains
    from darlei.store.db import Store

    with Store.open(args.brain, readonly=True) as store:
        brain_cfg = store.config()
        versions = [v for v in brains.versions(store) if v.status == "ok"]
    with Store.open(args.independent, readonly=True) as store:
        indep_cfg = store.config()
    if brain_cfg.seed != indep_cfg.seed:
        raise SystemExit(f"the runs have other seeds ({brain_cfg.seed}, {indep_cfg.seed})")
    seed = brain_cfg.seed
    mlp = worker_config(indep_cfg, 1)
    limbs = worker_config(dataclasses.replace(brain_cfg, train=dataclasses.replace(
        brain_cfg.train, zero_shot_steps=brain_cfg.evolution.brain_zero_shot_steps)), 1)
    probe = dataclasses.replace(limbs, train=dataclasses.replace(limbs.train,
                                                                zero_shot_steps=ZERO_SHOT_STEPS))
    final = versions[-1]

    def brain_bytes(version: int) -> bytes:
        return (args.brain / brains.version_file(version)).read_bytes()

    items = []
    for run, name in ((args.brain, "brain"), (args.independent, "independent")):
        for rec in best_done(run, args.best):
            xml = genome_xml(rec.genome_json, brain_cfg.morphology)
            for k in range(args.seeds):
                s = derive_seed(seed, "exp_brain", name, rec.id, k)
                items.append((f"{name}/{rec.id}/scratch/{k}", make_job(mlp, s, xml, name=rec.id),
                              {"group": f"{name} best", "agent": rec.id, "mode": "scratch",
                               "run_fitness": rec.fitness}))
                if name == "brain":
                    v = int(rec.result.brain_version)
                    items.append((f"{name}/{rec.id}/brain/{k}", make_job(
                        limbs, s, xml, name=rec.id, parent_checkpoint=brain_bytes(v),
                        parent_id=f"brain v{v:05d}", brain_version=v),
                        {"group": "brain best", "agent": rec.id, "mode": "from brain",
                         "run_fitness": rec.fitness, "version": v}))
    held = initial_pool(brain_cfg.morphology, args.held_out, derive_seed(seed, "exp_brain_held"),
                        id_prefix="x")
    for g in held:
        xml = to_xml(g, brain_cfg.morphology)
        s = derive_seed(seed, "exp_brain", "held", g.id)
        for version, label in ((final.version, "final brain"), (0, "untrained")):
            items.append((f"held/{g.id}/zero/{version}", make_job(
                probe, s, xml, name=g.id, parent_checkpoint=brain_bytes(version),
                parent_id=f"brain v{version:05d}", brain_version=version, zero_shot_only=True),
                {"group": "held-out", "agent": g.id, "mode": f"{label} zero-shot",
                 "version": version}))
        items.append((f"held/{g.id}/scratch", make_job(mlp, s, xml, name=g.id),
                      {"group": "held-out", "agent": g.id, "mode": "scratch"}))
    context = {"seed": seed, "brain_run": str(args.brain), "independent_run": str(args.independent),
               "final_version": final.version, "final_env_steps": final.env_steps,
               "budget": brain_cfg.train.total_steps, "zero_shot_steps": ZERO_SHOT_STEPS,
               "brain_config": cfg.to_dict(brain_cfg)["ppo"], "best": args.best,
               "seeds": args.seeds, "held_out": [g.id for g in held]}
    return items, context


def retrain(args: argparse.Namespace) -> None:
    from darlei.execution.batch import Planned, run_batch
    from darlei.execution.executors import LocalExecutor

    data = _load(args.json)
    items, context = plan(args)
    data["context"] = context
    todo = [(n, j, w) for n, j, w in items if n not in data["trainings"]]
    print(f"{len(items)} trainings, {len(items) - len(todo)} done, {len(todo)} to go", flush=True)
    what = {n: w for n, _, w in todo}

    def store(item: Planned, outcome) -> None:
        row = dict(what[item.name])
        if outcome.ok:
            r = outcome.result
            curve = [(c["env_steps"], c["fitness"]) for c in r.curve]
            row.update(fitness=r.fitness, zero_shot=_finite(r.zero_shot_fitness),
                       env_steps=r.env_steps, wall_s=r.wall_s, curve=curve)
        else:
            row.update(failure=outcome.error)
        data["trainings"][item.name] = row
        _save(args.json, data)
        print(f"{item.name}: {row.get('fitness', row.get('failure'))}", flush=True)

    with LocalExecutor(args.workers) as executor:
        run_batch(executor, [Planned(n, j, n) for n, j, _ in todo], store)
    _save(args.json, data)


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _mean_se(values: list[float]) -> tuple[float, float]:
    if not values:
        return math.nan, math.nan
    m = statistics.fmean(values)
    return m, (statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else math.nan)


def summarise(data: dict, independent_dir: Path | None, brain_dir: Path | None) -> dict:
    """The experiment's figures from its trainings (and the runs, for the early-fitness goal)."""
    rows = list(data["trainings"].values())

    def per_agent(group: str, mode: str) -> dict[str, list[float]]:
        out: dict[str, list[float]] = {}
        for r in rows:
            if r["group"] == group and r["mode"] == mode and r.get("fitness") is not None:
                out.setdefault(r["agent"], []).append(r["fitness"])
        return out

    groups = {}
    for key, group, mode in (("brain_best_from_brain", "brain best", "from brain"),
                             ("brain_best_scratch", "brain best", "scratch"),
                             ("independent_best_scratch", "independent best", "scratch")):
        agents = per_agent(group, mode)
        m, se = _mean_se([statistics.fmean(v) for v in agents.values()])
        groups[key] = {"mean": m, "se": se, "agents": agents}
    held = {}
    for mode in ("final brain zero-shot", "untrained zero-shot", "scratch"):
        agents = per_agent("held-out", mode)
        m, se = _mean_se([statistics.fmean(v) for v in agents.values()])
        held[mode] = {"mean": m, "se": se, "agents": agents}
    zs = [r["zero_shot"] for r in rows if r["mode"] == "from brain" and r.get("zero_shot") is not None]
    out = {"context": data.get("context", {}), "groups": groups, "held_out": held,
           "best_zero_shot_mean": statistics.fmean(zs) if zs else None}
    ind = groups["independent_best_scratch"]["mean"]
    out["goal_best_ratio"] = groups["brain_best_from_brain"]["mean"] / ind if ind else None
    sc = held["scratch"]["mean"]
    out["goal_held_out_ratio"] = held["final brain zero-shot"]["mean"] / sc if sc else None
    if independent_dir is not None and brain_dir is not None:
        out["early"] = early_goal(independent_dir, brain_dir)
    return out


def early_goal(independent_dir: Path, brain_dir: Path) -> dict:
    """How many brain-run children reach the independent run's median child fitness within
    EARLY env steps (their fitness at the first update past it, from their curve.json)."""
    from darlei.analysis.run import open_run

    ind = open_run(independent_dir)
    median = statistics.median(r.fitness for r in ind.agents if r.generation > 0
                               and r.status == "done" and r.fitness is not None)
    run = open_run(brain_dir)
    early = []
    for r in run.agents:
        if r.generation == 0 or r.status != "done":
            continue
        at = next((c["fitness"] for c in run.curve(r.id) if c["env_steps"] >= EARLY), None)
        if at is not None and math.isfinite(at):
            early.append(at)
    reach = sum(f >= median for f in early)
    return {"independent_median_child": median, "brain_children": len(early),
            "reached": reach, "fraction": reach / len(early) if early else None,
            "brain_median_at_25k": statistics.median(early) if early else None}


def report(args: argparse.Namespace) -> None:
    data = _load(args.json)
    ctx = data.get("context", {})
    s = summarise(data, Path(ctx["independent_run"]) if ctx else None,
                  Path(ctx["brain_run"]) if ctx else None)
    g, h = s["groups"], s["held_out"]
    print(f"5 best, retrained with {ctx.get('seeds')} seeds (mean of creature means +- SE):")
    for key, label in (("brain_best_from_brain", "brain run's, from the brain version they "
                        "started from"), ("brain_best_scratch", "brain run's, from scratch (MLP)"),
                       ("independent_best_scratch", "independent run's, from scratch (MLP)")):
        print(f"  {label}: {g[key]['mean']:.3f} +- {g[key]['se']:.3f}")
    print(f"held-out bodies ({len(ctx.get('held_out', []))}):")
    for mode in ("final brain zero-shot", "untrained zero-shot", "scratch"):
        print(f"  {mode}: {h[mode]['mean']:.3f} +- {h[mode]['se']:.3f}")
    print(f"goal 1 (brain best >= 1.5x independent best): {s['goal_best_ratio']:.2f}x")
    print(f"goal 2 (held-out zero-shot >= 0.5x from scratch): {s['goal_held_out_ratio']:.2f}x")
    if "early" in s:
        e = s["early"]
        at = e["brain_median_at_25k"]
        print(f"goal 3 (a brain child at the independent median child fitness "
              f"{e['independent_median_child']:.3f} within {EARLY:,} steps): {e['reached']} of "
              f"{e['brain_children']} (their median at 25k: "
              f"{'-' if at is None else f'{at:.3f}'})")
    _save(args.data, {"summary": s, "trainings": {k: {kk: vv for kk, vv in v.items()
                                                      if kk != "curve"}
                                                  for k, v in data["trainings"].items()}})
    print(f"wrote {args.data}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("retrain")
    r.add_argument("--brain", type=Path, required=True)
    r.add_argument("--independent", type=Path, required=True)
    r.add_argument("--best", type=int, default=5)
    r.add_argument("--seeds", type=int, default=3)
    r.add_argument("--held-out", type=int, default=20)
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--json", type=Path, default=RESULTS)
    p = sub.add_parser("report")
    p.add_argument("--json", type=Path, default=RESULTS)
    p.add_argument("--data", type=Path, default=DATA)
    args = ap.parse_args()
    if args.command == "retrain":
        retrain(args)
    else:
        report(args)


if __name__ == "__main__":
    main()

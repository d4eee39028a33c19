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
  untrained policy) zero-shot, each body trained from scratch with the MLP for the budget, and
  the final brain fine-tuned on it for the budget, as it is and with version 0's exploration
  noise.

`report` prints the tables and the goals, and writes the figures the docs quote to
docs/data/brain/exp_brain.json (with the per-training figures, so the tables regenerate):

    python benchmarks/exp_brain.py retrain --brain runs/repeats/brain-s1 \\
        --independent runs/repeats/aging-s1 [--best 5] [--seeds 3] [--held-out 20] [--workers 2]
    python benchmarks/exp_brain.py report [--json benchmarks/results/exp_brain.json]
    python benchmarks/exp_brain.py across docs/data/brain/exp_brain-s*.json   # over seeds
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
HELD_MODES = ("final brain zero-shot", "untrained zero-shot", "scratch", "final brain fine-tuned",
              "final brain fine-tuned, fresh exploration")
"""How each held-out body is measured: the last brain version and version 0 zero-shot, the MLP
from scratch, the last brain version fine-tuned for the budget (the brain as a new body's
start), and the same with version 0's exploration noise (evolution.brain_exploration=fresh's
start; for a 'merged' brain, whose noise shrank with every merge, it tells the two apart)."""
PAIRED = (("held_out_minus_scratch", "final brain zero-shot", "scratch"),
          ("held_out_minus_untrained", "final brain zero-shot", "untrained zero-shot"),
          ("held_out_tuned_minus_scratch", "final brain fine-tuned", "scratch"),
          ("held_out_fresh_minus_scratch", "final brain fine-tuned, fresh exploration", "scratch"))
"""The held-out comparisons made body by body: (summary key, mode, minus mode)."""
CURVE_AT = (EARLY, 50_000, 100_000)
"""Env steps at which the report reads both runs' children off their curves."""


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
    from darlei.rl.brain import with_exploration_of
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
    fresh_noise = with_exploration_of(brain_bytes(final.version), brain_bytes(0))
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
        items.append((f"held/{g.id}/tuned", make_job(
            limbs, s, xml, name=g.id, parent_checkpoint=brain_bytes(final.version),
            parent_id=f"brain v{final.version:05d}", brain_version=final.version),
            {"group": "held-out", "agent": g.id, "mode": "final brain fine-tuned",
             "version": final.version}))
        items.append((f"held/{g.id}/tuned-fresh", make_job(
            limbs, s, xml, name=g.id, parent_checkpoint=fresh_noise,
            parent_id=f"brain v{final.version:05d}", brain_version=final.version),
            {"group": "held-out", "agent": g.id,
             "mode": "final brain fine-tuned, fresh exploration", "version": final.version}))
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


def _difference(a: dict[str, list[float]], b: dict[str, list[float]]) -> dict:
    """Mean of a's body means minus b's, its SE the root of the sum of squares (other bodies)."""
    (ma, sa), (mb, sb) = (_mean_se([statistics.fmean(v) for v in g.values()]) for g in (a, b))
    return {"mean": ma - mb, "se": math.hypot(sa, sb)}


def _paired(a: dict[str, list[float]], b: dict[str, list[float]]) -> dict:
    """Per body (the bodies both have) a's mean minus b's: mean, SE, and how many are above 0."""
    d = [statistics.fmean(a[k]) - statistics.fmean(b[k]) for k in a if k in b]
    m, se = _mean_se(d)
    return {"mean": m, "se": se, "above": sum(x > 0 for x in d), "bodies": len(d)}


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
    for mode in HELD_MODES:
        agents = per_agent("held-out", mode)
        m, se = _mean_se([statistics.fmean(v) for v in agents.values()])
        held[mode] = {"mean": m, "se": se, "agents": agents}
    zs = [r["zero_shot"] for r in rows
          if r["mode"] == "from brain" and r.get("zero_shot") is not None]
    out = {"context": data.get("context", {}), "groups": groups, "held_out": held,
           "best_zero_shot_mean": statistics.fmean(zs) if zs else None,
           "brain_minus_independent": _difference(groups["brain_best_from_brain"]["agents"],
                                                  groups["independent_best_scratch"]["agents"]),
           "brain_lift": _paired(groups["brain_best_from_brain"]["agents"],
                                 groups["brain_best_scratch"]["agents"]),
           **{key: _paired(held[a]["agents"], held[b]["agents"]) for key, a, b in PAIRED}}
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

    runs = {"independent": children(open_run(independent_dir)),
            "brain": children(open_run(brain_dir))}
    median = runs["independent"]["median"]
    early = runs["brain"]["at"][EARLY]
    reach = sum(f >= median for f in early)
    return {"independent_median_child": median, "brain_children": len(early),
            "reached": reach, "fraction": reach / len(early) if early else None,
            "brain_median_at_25k": statistics.median(early) if early else None,
            "children": {name: {"fitness": c["fitness"], "median": c["median"],
                                "speed": c["speed"],
                                "median_at": {str(k): statistics.median(v) if v else None
                                              for k, v in c["at"].items()}}
                         for name, c in runs.items()}}


def children(run) -> dict:
    """A run's done children: their fitness (mean, SE), median, forward speed (mean, SE) and
    their fitness on their curve at each of CURVE_AT env steps (the first update past it)."""
    kids = [r for r in run.agents if r.generation > 0 and r.status == "done"
            and r.fitness is not None]
    speeds = [r.result.forward_speed for r in kids
              if r.result is not None and math.isfinite(r.result.forward_speed)]
    at: dict[int, list[float]] = {k: [] for k in CURVE_AT}
    for r in kids:
        curve = run.curve(r.id)
        for k in CURVE_AT:
            f = next((c["fitness"] for c in curve if c["env_steps"] >= k), None)
            if f is not None and math.isfinite(f):
                at[k].append(f)
    fit = [r.fitness for r in kids]
    return {"fitness": _mean_se(fit), "median": statistics.median(fit) if fit else math.nan,
            "speed": _mean_se(speeds), "at": at}


def _pm(x: dict) -> str:
    return f"{x['mean']:+.3f} +- {x['se']:.3f}"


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
    print(f"  brain run's from the brain - independent run's: {_pm(s['brain_minus_independent'])}")
    lift = s["brain_lift"]
    print(f"  the brain's lift on its own 5 best (from the brain - from scratch, per body): "
          f"{_pm(lift)} ({lift['above']} of {lift['bodies']} above 0)")
    if s["best_zero_shot_mean"] is not None:
        print(f"  their zero-shot fitness before fine-tuning: {s['best_zero_shot_mean']:.3f}")
    print(f"held-out bodies ({len(ctx.get('held_out', []))}):")
    for mode in HELD_MODES:
        print(f"  {mode}: {h[mode]['mean']:.3f} +- {h[mode]['se']:.3f}")
    for key, a, b in PAIRED:
        d = s[key]
        print(f"  {a} - {b}, per body: {_pm(d)} ({d['above']} of {d['bodies']} above 0)")
    print(f"goal 1 (brain best >= 1.5x independent best): {s['goal_best_ratio']:.2f}x")
    print(f"goal 2 (held-out zero-shot >= 0.5x from scratch): {s['goal_held_out_ratio']:.2f}x")
    if "early" in s:
        e = s["early"]
        at = e["brain_median_at_25k"]
        print(f"goal 3 (a brain child at the independent median child fitness "
              f"{e['independent_median_child']:.3f} within {EARLY:,} steps): {e['reached']} of "
              f"{e['brain_children']} (their median at 25k: "
              f"{'-' if at is None else f'{at:.3f}'})")
        print("children of each run: fitness mean +- SE (median), forward speed m/s, median "
              f"fitness at {' / '.join(f'{k:,}' for k in CURVE_AT)} env steps:")
        for name, c in e["children"].items():
            (fm, fs), (sm, ss) = c["fitness"], c["speed"]
            meds = " / ".join("-" if v is None else f"{v:.3f}" for v in c["median_at"].values())
            print(f"  {name}: {fm:.3f} +- {fs:.3f} ({c['median']:.3f}), {sm:.3f} +- {ss:.3f} m/s, "
                  f"{meds}")
    _save(args.data, {"summary": s, "trainings": {k: {kk: vv for kk, vv in v.items()
                                                      if kk != "curve"}
                                                  for k, v in data["trainings"].items()}})
    print(f"wrote {args.data}")


def across(paths: list[Path]) -> dict:
    """The experiment over seeds, from the committed data of `report` (one file per seed):
    per seed the brain's 5 best minus the independent run's, the goals' ratios; over seeds the
    mean of each, its SE between seeds and a paired t (n - 1 degrees of freedom)."""
    per_seed = []
    for path in paths:
        s = json.loads(path.read_text())["summary"]
        per_seed.append({"seed": s["context"].get("seed"), "file": path.name,
                         "difference": s["brain_minus_independent"]["mean"],
                         "best_ratio": s["goal_best_ratio"],
                         "held_out_ratio": s["goal_held_out_ratio"],
                         "early_fraction": (s.get("early") or {}).get("fraction")})
    over = {}
    for key in ("difference", "best_ratio", "held_out_ratio", "early_fraction"):
        vals = [p[key] for p in per_seed if p[key] is not None]
        m, se = _mean_se(vals)
        over[key] = {"mean": m, "se": se, "seeds": len(vals),
                     "t": m / se if key == "difference" and se and math.isfinite(se) else None}
    return {"per_seed": per_seed, "across": over}


def print_across(paths: list[Path]) -> None:
    if not paths:
        raise SystemExit("across: no data files given (docs/data/brain/exp_brain-s*.json)")
    a = across(paths)
    print("seed  brain 5 best - independent  x independent  held-out x scratch  early fraction")
    for p in a["per_seed"]:
        early = "-" if p["early_fraction"] is None else f"{p['early_fraction']:.2f}"
        print(f"{p['seed']!s:>4}  {p['difference']:+26.3f}  {p['best_ratio']:13.2f}  "
              f"{p['held_out_ratio']:18.2f}  {early:>14}")
    o = a["across"]
    d = o["difference"]
    if d["seeds"] < 2:
        print(f"one seed: no spread between runs yet (difference {d['mean']:+.3f})")
    else:
        print(f"over {d['seeds']} seeds: difference {d['mean']:+.3f} +- {d['se']:.3f} "
              f"(t = {d['t']:.2f}, {d['seeds'] - 1} degrees of freedom); x independent "
              f"{o['best_ratio']['mean']:.2f} +- {o['best_ratio']['se']:.2f}; held-out x scratch "
              f"{o['held_out_ratio']['mean']:.2f} +- {o['held_out_ratio']['se']:.2f}")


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
    a = sub.add_parser("across", help="the experiment over seeds, from report's data files")
    a.add_argument("data", type=Path, nargs="*")
    args = ap.parse_args()
    if args.command == "retrain":
        retrain(args)
    elif args.command == "across":
        print_across(args.data)
    else:
        report(args)


if __name__ == "__main__":
    main()

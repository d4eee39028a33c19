"""The population experiment (issue #23): the paper's P = 100 on a laptop, and its budget.

`calibrate` picks the training budget of the `population` preset. It samples the first
`--creatures` initial creatures of the paper's population (P = 100, the run's seed), trains
each with `--seeds` seeds at every candidate budget (`--budgets`, env steps), through the
trainer the CLI and the evolution use (`darlei.rl.train.train`). One training per creature and
seed runs to the largest budget and the smaller ones are read off its curve (`at_budget`: a
shorter training is exactly its first updates). It reports per budget:

- between: the spread between creatures, the standard deviation of the creature means;
- within: the spread between seeds of one creature, the pooled within-creature standard
  deviation (root of the mean of the per-creature variances);
- their ratio, and the mean wall time and env steps/s of one training.

A budget at which `between` clearly exceeds `within` lets one training per creature rank the
bodies, which is what a tournament needs. Each finished training is appended to the JSON at
once and skipped on a rerun, so the script resumes after a kill (a training that stopped short
of a larger budget given later is trained again to it). Each creature trains with two
seeds in turn, then the third seeds follow (`order`), so a calibration stopped early has both
spreads over its first creatures.

    python benchmarks/exp_population.py calibrate [--budgets 50000,100000,150000]
        [--creatures 10] [--seeds 3] [--num-envs 128] [--horizon 16] [--threads 1]
    python benchmarks/exp_population.py calibrate --table

`verdict` answers the question beyond one noisy training: it retrains the `--best` fittest
agents of each run and the `--best` fittest initial creatures (generation 0, the same in every
run of one seed) with `--seeds` new seeds each (`darlei.experiments.noise.measure`: resumable,
stored in each run's store), and compares the groups' means of the retrained fitness alone
(the run's own training chose the agents, so it is biased upwards and left out). The
standard error of a group is the spread of its creatures' retrained means over the square root
of their number; a difference's is the root of the sum of the squares. Differences: every run
against the initial creatures, and the `--initial-from` run (the tournament) against each other.

    python benchmarks/exp_population.py verdict aging=runs/population-aging \
        random_search=runs/population-random fitness_sharing=runs/population-sharing
        [--best 5] [--seeds 3] [--workers 2] [--initial-from aging]

`tables` prints the docs' tables of the repeated runs (issue #27) from the committed verdict
that the queue of benchmarks/exp_repeats.py writes, as markdown ready to paste: per seed each
group's retrained mean and the differences aging minus random search, across seeds the mean
difference, its SE between seeds and a paired t-test (`darlei.analysis.verdict`):

    python benchmarks/exp_population.py tables docs/data/population/verdict.json

`run` prints one run's tables (per generation beside random parents, mutation effects against
the parents' run and retrained fitness with their neutral bands: `darlei.analysis.markdown`)
from its committed table or its run directory:

    python benchmarks/exp_population.py run docs/data/population/runs/aging-s1.json.gz
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

from darlei import config as cfg
from darlei.execution.batch import worker_config
from darlei.seeding import derive_seed

RESULTS = Path("benchmarks/results/exp_population_calibration.json")
VERDICT = Path("benchmarks/results/exp_population_verdict.json")
PAPER_POPULATION = 100
"""The paper's P: the creatures are the first of its initial population."""


FITNESS_WINDOW = 50_000
"""Env steps the fitness is averaged over, the same at every budget (see `at_budget`)."""


def calibration_config(steps: int, num_envs: int, horizon: int, minibatch: int,
                       seed: int) -> cfg.RunConfig:
    """The demo preset at a budget of `steps` env steps with `num_envs` x `horizon` batches."""
    return cfg.merge(cfg.preset("demo"), {
        "seed": seed,
        "task": {"num_envs": num_envs},
        "ppo": {"horizon": horizon, "minibatch_size": minibatch},
        "train": {"total_steps": steps, "fitness_window": FITNESS_WINDOW},
    })


def at_budget(curve: list[dict], steps: int) -> dict | None:
    """The curve record a training of `steps` env steps ends on: nothing in a training depends
    on its budget (the learning rate follows the KL, the fitness window is fixed), so a
    training of B steps is the first updates of a longer one with the same seed, and its
    fitness is the longer one's curve at the first update with env steps >= B (checked by
    tests/test_exp_population.py)."""
    return next((r for r in curve if r["env_steps"] >= steps), None)


def creatures(count: int, seed: int) -> list:
    """The first `count` creatures (by candidate index) of the paper's initial population."""
    from darlei.morphology.sample import initial_pool

    pool = initial_pool(cfg.preset("demo").morphology, PAPER_POPULATION, seed)
    return pool[:count]


def _load(path: Path) -> dict:
    if path.is_file():
        return json.loads(path.read_text())
    return {"experiment": "population_calibration", "trainings": []}


def _save(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def spearman(a: list[float], b: list[float]) -> float:
    """Rank correlation of two equally long lists (no ties expected in fitness means)."""
    def ranks(x: list[float]) -> list[int]:
        order = sorted(range(len(x)), key=lambda i: x[i])
        r = [0] * len(x)
        for pos, i in enumerate(order):
            r[i] = pos
        return r

    if len(a) < 3:
        return math.nan
    return statistics.correlation([float(v) for v in ranks(a)], [float(v) for v in ranks(b)])


def creature_means(trainings: list[dict], steps: int) -> dict[str, float]:
    """Each creature's mean fitness over its seeds at a budget (creatures with >= 2 seeds)."""
    by: dict[str, list[float]] = {}
    for t in trainings:
        if t["steps"] == steps and math.isfinite(t["fitness"]):
            by.setdefault(t["creature"], []).append(t["fitness"])
    return {c: statistics.mean(f) for c, f in by.items() if len(f) >= 2}


def summarise(trainings: list[dict]) -> list[dict]:
    """Per budget: between- and within-creature spreads of fitness, ratio, time per training,
    and the rank correlation of the creature means with the largest budget's (does a cheap
    budget rank the bodies as a longer training would?)."""
    out = []
    largest = creature_means(trainings, max((t["steps"] for t in trainings), default=0))
    for steps in sorted({t["steps"] for t in trainings}):
        rows = [t for t in trainings if t["steps"] == steps and math.isfinite(t["fitness"])]
        by: dict[str, list[float]] = {}
        for t in rows:
            by.setdefault(t["creature"], []).append(t["fitness"])
        full = {c: f for c, f in by.items() if len(f) >= 2}
        means = [statistics.mean(f) for f in full.values()]
        both = [c for c in full if c in largest]
        between = statistics.stdev(means) if len(means) >= 2 else math.nan
        within = (math.sqrt(statistics.mean(statistics.variance(f) for f in full.values()))
                  if full else math.nan)
        out.append({
            "steps": steps, "creatures": len(full), "trainings": len(rows),
            "between_sd": between, "within_sd": within,
            "ratio": between / within if within and math.isfinite(within) else math.nan,
            "mean_fitness": statistics.mean(means) if means else math.nan,
            "wall_s": statistics.mean(t["wall_s"] for t in rows) if rows else math.nan,
            "steps_per_s": statistics.mean(t["steps_per_s"] for t in rows) if rows else math.nan,
            "cpu_s": (statistics.mean(t["cpu_s"] for t in rows if "cpu_s" in t)
                      if any("cpu_s" in t for t in rows) else math.nan),
            "rank_vs_largest": spearman([statistics.mean(full[c]) for c in both],
                                        [largest[c] for c in both]),
        })
    return out


def table(summary: list[dict]) -> str:
    """The calibration as a markdown table."""
    lines = ["| env steps | creatures x seeds | between creatures (sd of means) | "
             "within (pooled sd over seeds) | ratio | mean fitness | wall s per training | "
             "env steps/s | CPU s per training | rank correlation with the largest budget |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['steps']:,} | {s['creatures']} ({s['trainings']} trainings) | "
                     f"{s['between_sd']:.3f} | {s['within_sd']:.3f} | {s['ratio']:.2f} | "
                     f"{s['mean_fitness']:.3f} | {s['wall_s']:.0f} | {s['steps_per_s']:,.0f} | "
                     f"{s['cpu_s']:.0f} | {s.get('rank_vs_largest', math.nan):.2f} |")
    return "\n".join(lines)


def budget_rows(curve: list[dict], budgets: list[int]) -> list[dict]:
    """What a training of each budget would have ended with, read off one longer curve."""
    rows = []
    for steps in budgets:
        r = at_budget(curve, steps)
        if r is not None:
            rows.append({"steps": steps, "fitness": r["fitness"], "env_steps": r["env_steps"],
                         "forward_speed": r["forward_speed"], "mean_return": r["mean_return"],
                         "wall_s": r["wall_s"], "steps_per_s": r["env_steps"] / r["wall_s"]})
    return rows


def order(bodies: list, seeds: int) -> list[tuple]:
    """(creature, seed index) in training order: two seeds of each creature in turn, then the
    further seeds, so a calibration stopped early has both spreads over its first creatures."""
    first = min(2, seeds)
    return ([(g, k) for g in bodies for k in range(first)]
            + [(g, k) for k in range(first, seeds) for g in bodies])


def _cpu_s() -> float:
    """CPU seconds this process has used (on a loaded machine, near what the work would take
    on an idle core: the wall time then says more about the neighbours)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def calibrate(args: argparse.Namespace) -> None:
    from darlei.contracts.job import make_job
    from darlei.morphology.mjcf import to_xml
    from darlei.rl.train import train

    budgets = sorted(int(b) for b in args.budgets.split(","))
    data = _load(args.json)
    data["settings"] = {"seed": args.seed, "creatures": args.creatures, "seeds": args.seeds,
                        "num_envs": args.num_envs, "horizon": args.horizon,
                        "minibatch_size": args.minibatch, "budgets": budgets,
                        "fitness_window": FITNESS_WINDOW, "base": "demo preset",
                        "trained_to": budgets[-1], "threads": args.threads}
    reached: dict[tuple[str, int], int] = {}
    for t in data["trainings"]:
        key = (t["creature"], t["seed"])
        reached[key] = max(reached.get(key, 0), t["steps"])
    done = {key for key, steps in reached.items() if steps >= budgets[-1]}
    bodies = creatures(args.creatures, args.seed)
    print(f"{len(bodies)} creatures of the paper's population (seed {args.seed}): "
          + ", ".join(f"{g.id} ({g.num_limbs} limbs)" for g in bodies), flush=True)
    # in this process, so one SIGSTOP to its pid pauses the calibration (another engineer's
    # benchmark may); --threads 1 gives each training what an evolution worker has on 2 cores
    config = worker_config(calibration_config(budgets[-1], args.num_envs, args.horizon,
                                              args.minibatch, args.seed), args.threads)
    for g, k in order(bodies, args.seeds):
        seed = derive_seed(args.seed, "calibration", g.id, k)
        if (g.id, seed) in done:
            continue
        cpu0 = _cpu_s()
        r = train(make_job(config, seed, to_xml(g, config.morphology), name=g.id))
        cpu = _cpu_s() - cpu0
        rows = budget_rows(list(r.curve), budgets)
        data["trainings"] = [t for t in data["trainings"]  # a shorter training, replaced
                             if (t["creature"], t["seed"]) != (g.id, seed)]
        for row in rows:  # CPU time pro rata of the env steps: what a quiet core would take
            data["trainings"].append({"creature": g.id, "limbs": g.num_limbs, "seed": seed,
                                      "seed_index": k, "threads": args.threads,
                                      "cpu_s": cpu * row["env_steps"] / r.env_steps, **row})
        data["summary"] = summarise(data["trainings"])
        _save(args.json, data)
        print(f"{g.id} seed {k}: fitness "
              + ", ".join(f"{t['fitness']:.3f} at {t['steps'] // 1000}k" for t in rows)
              + f" in {r.wall_s:.0f} s ({r.env_steps_per_s:,.0f} env steps/s)", flush=True)
    data["summary"] = summarise(data["trainings"])
    _save(args.json, data)
    print(table(data["summary"]), flush=True)


def group_row(name: str, agents: list[tuple[str, float, list[float]]]) -> dict:
    """One group's figures from (agent id, run fitness, retrained fitnesses) per agent."""
    means = [statistics.fmean(r) for _, _, r in agents if r]
    return {"group": name, "agents": [a for a, _, _ in agents],
            "run_fitness": statistics.fmean(f for _, f, _ in agents) if agents else math.nan,
            "retrained": {a: r for a, _, r in agents},
            "creature_means": means,
            "mean": statistics.fmean(means) if means else math.nan,
            "se": statistics.stdev(means) / math.sqrt(len(means)) if len(means) > 1 else math.nan,
            "trainings": sum(len(r) for _, _, r in agents)}


def difference(a: dict, b: dict) -> dict:
    """a's mean minus b's, with its standard error (independent groups)."""
    return {"a": a["group"], "b": b["group"], "difference": a["mean"] - b["mean"],
            "se": math.hypot(a["se"], b["se"])}


def verdict_table(groups: list[dict], diffs: list[dict]) -> str:
    lines = ["| group | agents | their run fitness (mean) | retrained mean ± SE | trainings |",
             "|---|---|---|---|---|"]
    lines += [f"| {g['group']} | {', '.join(g['agents'])} | {g['run_fitness']:.3f} | "
              f"{g['mean']:.3f} ± {g['se']:.3f} | {g['trainings']} |" for g in groups]
    lines += ["", "| comparison | difference ± SE | in SEs |", "|---|---|---|"]
    lines += [f"| {d['a']} - {d['b']} | {d['difference']:+.3f} ± {d['se']:.3f} | "
              f"{d['difference'] / d['se']:+.1f} |" for d in diffs]
    return "\n".join(lines)


def verdict(args: argparse.Namespace) -> None:
    from darlei.errors import DarleiError
    from darlei.experiments.noise import measure, seeds_for
    from darlei.store import retrains
    from darlei.store.db import Store

    runs = dict(item.split("=", 1) for item in args.runs)
    if args.initial_from not in runs:
        raise SystemExit(f"--initial-from {args.initial_from}: not one of {', '.join(runs)}")
    spec = f"best:{args.best}"
    groups = []
    for name, run_dir, initial in [*((n, d, False) for n, d in runs.items()),
                                   ("initial", runs[args.initial_from], True)]:
        print(f"{name}: {spec}{' of generation 0' if initial else ''} of {run_dir}, "
              f"{args.seeds} seeds", flush=True)
        try:  # a run whose engine still runs, or a directory without a run: one line
            ids = measure(Path(run_dir), spec, args.seeds, workers=args.workers,
                          initial=initial, on_event=lambda line: print(f"  {line}", flush=True))
        except DarleiError as e:
            raise SystemExit(f"verdict: {name} ({run_dir}): {e}") from None
        with Store.open(Path(run_dir), readonly=True) as store:
            by_id = {r.id: r for r in store.agents()}
            chosen = [by_id[i] for i in ids]  # the agents measure chose, fittest first
            rows = {(r.agent_id, r.seed): r for r in retrains.read(store)}
            seed = store.config().seed
        agents = []
        for rec in chosen:
            got = [rows.get((rec.id, s)) for s in seeds_for(seed, rec.id, args.seeds)]
            agents.append((rec.id, float(rec.fitness), [float(r.fitness) for r in got if r is
                           not None and r.status == "done" and r.fitness is not None]))
        groups.append(group_row(name, agents))
    by = {g["group"]: g for g in groups}
    evolved = args.initial_from
    # every run against the bodies it started from, then the tournament against the others
    diffs = [difference(by[n], by["initial"]) for n in runs]
    diffs += [difference(by[evolved], by[n]) for n in runs if n != evolved]
    data = {"runs": runs, "best": args.best, "seeds": args.seeds, "groups": groups,
            "differences": diffs}
    _save(args.json, data)
    print(verdict_table(groups, diffs), flush=True)


def run_tables(source: Path) -> None:
    """Print one run's markdown tables (see the module's `run`)."""
    from darlei.analysis.export import read_run_table
    from darlei.analysis.markdown import run_tables as tables
    from darlei.analysis.rundata import read_run
    from darlei.errors import DarleiError

    try:
        if source.is_dir():
            run = read_run(source)
            name, config, records, rows = (source.name, run.config, run.records, run.retrains)
        else:
            t = read_run_table(source)
            name, config, records, rows = t.name, t.config, t.records, t.retrains
    except DarleiError as e:
        raise SystemExit(f"run: {e}") from None
    print(tables(name, config, records, rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("calibrate", help="the spreads between creatures and between seeds")
    c.add_argument("--budgets", default="50000,100000,150000")
    c.add_argument("--creatures", type=int, default=10)
    c.add_argument("--seeds", type=int, default=3)
    c.add_argument("--seed", type=int, default=0, help="the population's seed")
    c.add_argument("--num-envs", type=int, default=128)
    c.add_argument("--horizon", type=int, default=16)
    c.add_argument("--minibatch", type=int, default=1024)
    c.add_argument("--threads", type=int, default=1,
                   help="torch and simulation threads per training (0: all cores)")
    c.add_argument("--json", type=Path, default=RESULTS)
    c.add_argument("--table", action="store_true", help="print the table of the JSON's trainings and stop")
    v = sub.add_parser("verdict", help="retrain each run's best and the best initial bodies")
    v.add_argument("runs", nargs="+", metavar="NAME=RUN_DIR")
    v.add_argument("--best", type=int, default=5)
    v.add_argument("--seeds", type=int, default=3)
    v.add_argument("--workers", type=int, default=2)
    v.add_argument("--initial-from", default="aging",
                   help="the run whose generation 0 gives the initial group (and the evolution "
                        "the others are compared with)")
    v.add_argument("--json", type=Path, default=VERDICT)
    t = sub.add_parser("tables", help="the docs' tables of the repeated runs, from their JSON")
    t.add_argument("verdict_json", type=Path)
    r = sub.add_parser("run", help="one run's tables, from its exported table or directory")
    r.add_argument("source", type=Path, help="a runs/*.json.gz table or a run directory")
    args = parser.parse_args()
    if args.command == "run":
        run_tables(args.source)
        return
    if args.command == "tables":
        from darlei.analysis.verdict import load, markdown
        from darlei.errors import DarleiError

        try:
            print(markdown(load(args.verdict_json)))
        except DarleiError as e:
            raise SystemExit(f"tables: {e}") from None
        return
    if args.command == "verdict":
        verdict(args)
        return
    if args.table:
        print(table(summarise(_load(args.json)["trainings"])))
        return
    calibrate(args)


if __name__ == "__main__":
    main()

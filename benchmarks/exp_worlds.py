"""The worlds experiment: do bodies evolved on harder ground learn new tasks faster (DERL)?

For each world (`flat`, `variable`) and seed: `darlei evolve` on the `demo` preset with a
training budget per creature of `--steps` (1M: the demo itself), then `darlei evaluate` of its
last generation, and of every child whose body differs between the two worlds' runs, on the
evaluation tasks (`--tasks`, default patrol, point_nav, obstacle,
incline) with `--eval-steps` env steps and `--eval-seeds` seeds per agent and task. Every step
resumes what exists, so the script can be stopped and started again. It writes, per world and
task, the evaluated agents' fitness reached and learning speed (area under the learning curve,
docs/evaluation.md), the paired comparison of the children whose bodies differ between the two
worlds' runs of a seed (`pairs`), and `darlei compare` of the evolutions.

    python benchmarks/exp_worlds.py [--seeds 0,1] [--steps 1000000] [--out runs/exp13]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

WORLDS = ("flat", "variable")


def _darlei(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "darlei", *args], check=True, stdout=subprocess.DEVNULL)


def _evolve(run_dir: Path, world: str, seed: int, steps: int) -> None:
    if (run_dir / "population.sqlite").is_file():
        _darlei("evolve", "--resume", "--run-dir", str(run_dir), "--json")
        return
    window = min(100_000, steps // 2)
    _darlei("evolve", "--run-dir", str(run_dir), "--seed", str(seed), "--json",
            "--set", f"task.world={world}", "--set", f"train.total_steps={steps}",
            "--set", f"train.fitness_window={window}")


def _summary(run_dir: Path, eval_steps: int) -> dict[str, dict]:
    """Per task: each evaluated agent's mean fitness reached and mean learning speed."""
    from darlei.analysis.evaluation import load

    out: dict[str, dict] = {}
    for row in load(run_dir):
        if row.status != "done" or row.steps != eval_steps:
            continue
        agent = out.setdefault(row.task, {}).setdefault(row.agent_id, {"fitness": [], "auc": []})
        agent["fitness"].append(row.fitness)
        agent["auc"].append(row.auc)
    return out


def _agents(run_dir: Path) -> list:
    """The run's agent records."""
    from darlei.store.db import Store

    with Store.open(run_dir, readonly=True) as store:
        return store.agents()


def _last_generation(run_dir: Path) -> list[str]:
    """The finished agents of the run's last generation (`--agents last-generation`)."""
    from darlei.experiments.choice import choose

    return [r.id for r in choose(_agents(run_dir), "last-generation")]


def _genomes(run_dir: Path, done_only: bool = False) -> dict[str, dict]:
    """Each agent's genome (parsed JSON) by id (only the finished agents' with `done_only`)."""
    return {r.id: json.loads(r.genome_json) for r in _agents(run_dir)
            if r.status == "done" or not done_only}


def _differing(runs: dict[str, Path]) -> list[str]:
    """The finished children whose genome differs between the two worlds' runs of a seed."""
    a, b = (_genomes(runs[w], done_only=True) for w in WORLDS)
    return sorted(i for i in a.keys() & b.keys() if a[i] != b[i])


def _pairs(out: Path, seeds: list[int], results: dict[str, dict]) -> dict[str, object]:
    """The paired comparison: the two worlds' runs of a seed share the initial population and
    the mutation draws of each child index, so a child id names the same body in both unless
    selection diverged. Per seed, which evaluated children differ; per task, the differences
    variable - flat of learning speed and fitness over the children that differ."""
    per_seed, diffs = {}, {}
    for seed in seeds:
        flat, variable = (results.get(w, {}).get(str(seed), {}) for w in WORLDS)
        g_flat, g_var = (_genomes(out / f"{w}_s{seed}") for w in WORLDS)
        tasks = sorted(set(flat) & set(variable))
        ids = sorted({a for t in tasks for a in flat[t]} & {a for t in tasks for a in variable[t]})
        differ = [a for a in ids if g_flat.get(a) != g_var.get(a)]
        per_seed[str(seed)] = {"children": ids, "differ": differ}
        for task in tasks:
            for a in differ:
                if a in flat[task] and a in variable[task]:
                    d = diffs.setdefault(task, {"auc": [], "fitness": []})
                    for m in ("auc", "fitness"):
                        d[m].append(statistics.mean(variable[task][a][m])
                                    - statistics.mean(flat[task][a][m]))
    summary = {}
    for task, d in diffs.items():
        n = len(d["auc"])
        summary[task] = {"pairs": n, **{
            f"{m}_diff": {"mean": statistics.mean(d[m]),
                          "se": statistics.stdev(d[m]) / n ** 0.5 if n > 1 else None,
                          "variable_higher": sum(x > 0 for x in d[m])} for m in ("auc", "fitness")}}
    return {"per_seed": per_seed, "by_task": summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps per creature")
    parser.add_argument("--tasks", default="patrol,point_nav,obstacle,incline")
    parser.add_argument("--eval-steps", type=int, default=1_000_000)
    parser.add_argument("--eval-seeds", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/exp13"))
    parser.add_argument("--json", type=Path, default=Path("benchmarks/results/exp_worlds.json"))
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    results: dict[str, dict] = {}
    pairs: dict = {"by_task": {}}
    for seed in seeds:
        runs = {w: args.out / f"{w}_s{seed}" for w in WORLDS}
        for world, run_dir in runs.items():
            print(f"{world} seed {seed}: evolve ...", flush=True)
            _evolve(run_dir, world, seed, args.steps)
        last = {w: _last_generation(r) for w, r in runs.items()}
        differ = _differing(runs)
        for world, run_dir in runs.items():
            agents = list(dict.fromkeys(last[world] + differ))
            print(f"{world} seed {seed}: evaluate {len(agents)} agents (the last generation and "
                  f"the children that differ between the worlds) on {args.tasks} ...", flush=True)
            _darlei("evaluate", str(run_dir), "--tasks", args.tasks, "--agents",
                    ",".join(agents), "--steps", str(args.eval_steps), "--seeds",
                    str(args.eval_seeds))
            results.setdefault(world, {})[str(seed)] = _summary(run_dir, args.eval_steps)
            means = {task: statistics.mean(statistics.mean(a["auc"]) for i, a in agents.items()
                                           if i in last[world])
                     for task, agents in results[world][str(seed)].items()}
            print("  last generation's mean learning speed: "
                  + ", ".join(f"{t} {v:.3f}" for t, v in means.items()), flush=True)
        done = [s for s in seeds if all(str(s) in results.get(w, {}) for w in WORLDS)]
        pairs = _pairs(args.out, done, results)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"experiment": "worlds", "steps": args.steps,
                                         "eval_steps": args.eval_steps,
                                         "eval_seeds": args.eval_seeds, "seeds": seeds,
                                         "tasks": args.tasks.split(","),
                                         "last_generation": {
                                             w: {str(s): _last_generation(args.out / f"{w}_s{s}")
                                                 for s in done} for w in WORLDS},
                                         "results": results, "pairs": pairs}, indent=1))
    for task, d in pairs["by_task"].items():
        a = d["auc_diff"]
        se = "-" if a["se"] is None else f"{a['se']:.3f}"
        print(f"{task}: learning speed variable - flat over {d['pairs']} differing bodies "
              f"{a['mean']:+.3f} ± {se} (variable higher on {a['variable_higher']})", flush=True)
    _darlei("compare", *[str(args.out / f"{w}_s{s}") for s in seeds for w in WORLDS],
            "--out", str(args.out / "compare"))


if __name__ == "__main__":
    main()

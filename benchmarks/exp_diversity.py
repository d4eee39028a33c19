"""The diversity-and-inheritance experiment: selection strategies against the aging tournament.

Each arm is `darlei evolve` on the `demo` preset (10 creatures, 5 tournaments per generation, 3
generations, 2 workers) with a smaller training budget per creature (`--steps`, default 250k
env steps instead of 1M, so that 15 runs fit in about an hour on 2 cores), run with several
seeds. The arms: the paper's aging tournament, fitness sharing, speciation, novelty, and the
aging tournament with inheritance, whose children train for half the steps (`--inherit-steps`)
from their parent's policy. Runs are resumed when they exist, so the script can be stopped and
started again. It writes, per run, the per-generation rows of `darlei compare` plus the
initial ancestors and body plans of the final population (the last `population` agents done:
the aging window the next tournament would draw from), and `darlei compare` pages.

    python benchmarks/exp_diversity.py [--seeds 0,1,2] [--steps 250000] [--out runs/exp12]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ARMS: dict[str, list[str]] = {
    "aging": [],
    "sharing": ["evolution.selection=fitness_sharing"],
    "speciation": ["evolution.selection=speciation"],
    "novelty": ["evolution.selection=novelty"],
    "inherit": ["evolution.inherit=parent"],
    "variable": ["task.world=variable"],
}
"""Arm name -> config overrides on top of the demo preset and the step budget (`variable`, the
aging tournament on variable terrain, is the worlds experiment's, not one of the default arms)."""
DEFAULT_ARMS = ("aging", "sharing", "speciation", "novelty", "inherit")


def _evolve(run_dir: Path, seed: int, overrides: list[str]) -> float:
    """Run (or resume) one evolution; the wall seconds it took."""
    if (run_dir / "population.sqlite").is_file():
        cmd = [sys.executable, "-m", "darlei", "evolve", "--resume", "--run-dir", str(run_dir),
               "--json"]
    else:
        cmd = [sys.executable, "-m", "darlei", "evolve", "--run-dir", str(run_dir), "--seed",
               str(seed), "--json"]
        for item in overrides:
            cmd += ["--set", item]
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def _final_population(run) -> dict:
    """Initial ancestors and body plans of the last `population` done agents."""
    from darlei.analysis import frames, genomes

    size = run.config.evolution.population
    done = sorted((r for r in run.records if r.status == "done" and r.order is not None),
                  key=lambda r: r.order)[-size:]
    ancestors = frames.initial_ancestors(run.records)
    plans = {d.topology for r in done if (d := genomes.describe(r.genome_json)) is not None}
    return {"agents": len(done), "surviving_ancestors": len({ancestors[r.id] for r in done}),
            "body_plans": len(plans),
            "best": max(r.fitness for r in done), "median": statistics.median(
                r.fitness for r in done)}


def _summary(run_dir: Path, wall_s: float | None) -> dict:
    from darlei.analysis.compare import compare_runs
    from darlei.analysis.rundata import read_run

    run = read_run(run_dir)
    compared = compare_runs([run])[0]
    rows = [{"generation": r.stats.generation, "best": r.stats.best, "median": r.stats.median,
             "surviving_ancestors": r.stats.surviving_ancestors,
             "body_plans": r.stats.topologies, "mean_distance": r.stats.mean_distance,
             "species": r.species, "env_steps": r.env_steps,
             "cumulative_env_steps": r.cumulative_env_steps, "wall_s": r.wall_s}
            for r in compared.rows]
    return {"run_dir": str(run_dir), "wall_s": wall_s, "generations": rows,
            "final_population": _final_population(run),
            "env_steps": rows[-1]["cumulative_env_steps"] if rows else 0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--steps", type=int, default=250_000, help="env steps per creature")
    parser.add_argument("--inherit-steps", type=int, default=None,
                        help="env steps of an inheriting child (default: half of --steps)")
    parser.add_argument("--arms", default=",".join(DEFAULT_ARMS))
    parser.add_argument("--out", type=Path, default=Path("runs/exp12"))
    parser.add_argument("--json", type=Path,
                        default=Path("benchmarks/results/exp_diversity.json"))
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    arms = args.arms.split(",")
    inherit_steps = args.inherit_steps or args.steps // 2
    budget = [f"train.total_steps={args.steps}",
              f"train.fitness_window={min(100_000, args.steps // 2)}"]
    results: dict[str, list[dict]] = {}
    for seed in seeds:
        for arm in arms:
            extra = ARMS[arm] + ([f"train.inherited_steps={inherit_steps}"]
                                 if arm == "inherit" else [])
            run_dir = args.out / f"{arm}_s{seed}"
            print(f"{arm} seed {seed} ...", flush=True)
            wall = _evolve(run_dir, seed, budget + extra)
            results.setdefault(arm, []).append(_summary(run_dir, wall))
            fp = results[arm][-1]["final_population"]
            print(f"  {wall / 60:.1f} min; final population: {fp['surviving_ancestors']} "
                  f"ancestors, {fp['body_plans']} body plans, best {fp['best']:.3f}", flush=True)
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"experiment": "diversity", "steps": args.steps,
                                             "inherit_steps": inherit_steps, "seeds": seeds,
                                             "arms": results}, indent=1))
    for arm in arms:
        subprocess.run([sys.executable, "-m", "darlei", "compare",
                        *[str(args.out / f"{arm}_s{s}") for s in seeds],
                        "--out", str(args.out / f"compare_{arm}")], check=True)
    subprocess.run([sys.executable, "-m", "darlei", "compare",
                    *[str(args.out / f"{arm}_s{seeds[0]}") for arm in arms],
                    "--out", str(args.out / "compare_arms")], check=True)


if __name__ == "__main__":
    main()

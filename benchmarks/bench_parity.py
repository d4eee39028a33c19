"""Parity benchmark: our PPO against rl_games 1.6.5 a2c_continuous on our own task.

Both trainers run side by side in this one process, for each creature and seed, on the same
LocomotionTask (same MJCF, settings and task seed), the same PPO settings (the demo preset:
256 envs x 32 steps, minibatch 8192, the Ant hyperparameters), the same env-step budget and
the same torch threads; the trainer that goes first alternates with the seed. Fitness (mean
reward per env step over the last 100k env steps), forward speed over the same window, env
steps/s and the mean learning rate are measured by one recorder around the task for both
(darlei/bench/rl_games_peer.py), and reported per run and as mean +- sd over the seeds.

Needs the parity extra: pip install -e ".[parity]". The full run (1M steps x 3 seeds x 2
trainers x 2 creatures) takes about 20 minutes of both cores of a 2-core machine; smoke-run it
small, e.g. python benchmarks/bench_parity.py --steps 60000 --seeds 0 --creatures quadruped.
darlei's update runs its trunk in bfloat16 where the CPU has AMX (ppo.cpu_bfloat16 auto);
--cpu-bfloat16 off compares float32 with float32.
Writes benchmarks/results/bench_parity.json (or --out) after every run.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch is imported (docs/training.md)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import torch  # noqa: E402

from darlei import config as cfg  # noqa: E402
from darlei.bench.rl_games_peer import (  # noqa: E402
    StepRecorder,
    require_rl_games,
    train_darlei,
    train_rl_games,
)
from darlei.errors import DarleiError  # noqa: E402
from darlei.io import finite, write_json  # noqa: E402
from darlei.rl.device import cpu_bfloat16  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
QUADRUPED = ROOT / "darlei" / "assets" / "quadruped.xml"
TRAINERS = {"darlei": train_darlei, "rl_games": train_rl_games}
MEASURES = ("fitness", "forward_speed", "mean_return", "env_steps_per_s", "sim_fraction",
            "mean_lr", "wall_s")


def parity_config(steps: int, envs: int, horizon: int, minibatch: int,
                  cpu_bfloat16: str = "auto") -> cfg.RunConfig:
    """The demo preset at the benchmark's size; the fitness window is 100k env steps (at most a
    quarter of the budget, so a smoke run still measures the end of its training). rl_games has
    no CPU mixed precision: `cpu_bfloat16` applies to darlei alone."""
    base = cfg.preset("demo")
    return dataclasses.replace(
        base,
        task=dataclasses.replace(base.task, num_envs=envs),
        ppo=dataclasses.replace(base.ppo, horizon=horizon, minibatch_size=minibatch,
                                cpu_bfloat16=cpu_bfloat16),
        train=dataclasses.replace(base.train, total_steps=steps,
                                  fitness_window=min(100_000, max(envs, steps // 4))))


def creature_xml(name: str, config: cfg.RunConfig) -> str:
    """'quadruped' (the bundled MJCF) or 'unimal:S' (the creature initial_pool draws for seed S)."""
    if name == "quadruped":
        return QUADRUPED.read_text()
    kind, _, seed = name.partition(":")
    if kind == "unimal" and seed.isdigit():
        from darlei.morphology.mjcf import to_xml
        from darlei.morphology.sample import initial_pool

        genome = initial_pool(config.morphology, 1, int(seed))[0]
        return to_xml(genome, config.morphology)
    raise DarleiError(f"unknown creature {name!r}: use quadruped or unimal:SEED")


def run_one(trainer: str, xml: str, config: cfg.RunConfig, seed: int) -> dict[str, Any]:
    from darlei.tasks.locomotion import LocomotionTask

    task = StepRecorder(LocomotionTask(xml, config.task, seed), config.train.fitness_window)
    try:
        return TRAINERS[trainer](task, config, seed)
    finally:
        task.close()


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and sd over seeds of each measure, per creature and trainer, and the comparison."""
    out: dict[str, Any] = {}
    for creature in dict.fromkeys(r["creature"] for r in runs):
        row: dict[str, Any] = {}
        for trainer in TRAINERS:
            sel = [r for r in runs if r["creature"] == creature and r["trainer"] == trainer]
            if not sel:
                continue
            row[trainer] = {"seeds": [r["seed"] for r in sel]}
            for m in MEASURES:
                xs = [r[m] for r in sel]
                row[trainer][m] = {"mean": statistics.fmean(xs),
                                   "sd": statistics.stdev(xs) if len(xs) > 1 else 0.0}
        if "darlei" in row and "rl_games" in row:
            d, g = row["darlei"], row["rl_games"]
            row["fitness_delta"] = d["fitness"]["mean"] - g["fitness"]["mean"]
            row["speed_delta"] = d["forward_speed"]["mean"] - g["forward_speed"]["mean"]
            row["steps_per_s_ratio"] = d["env_steps_per_s"]["mean"] / g["env_steps_per_s"]["mean"]
            row["meets_fitness_target"] = row["fitness_delta"] >= 0.0
            fit = {(r["seed"], r["trainer"]): r["fitness"] for r in runs
                   if r["creature"] == creature}
            both = [s for s in d["seeds"] if (s, "rl_games") in fit]
            wins = sum(fit[s, "darlei"] > fit[s, "rl_games"] for s in both)
            row["darlei_higher_on_seeds"] = f"{wins} of {len(both)}"
        out[creature] = row
    return out


def print_summary(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="parity: mean +- sd over seeds")
    for col in ("creature", "trainer", "fitness", "speed m/s", "env steps/s", "mean lr"):
        table.add_column(col)
    for creature, row in summary.items():
        for trainer in TRAINERS:
            if trainer not in row:
                continue
            t = row[trainer]

            def ms(m: str, digits: int, t: dict[str, Any] = t) -> str:
                return f"{t[m]['mean']:.{digits}f} +- {t[m]['sd']:.{digits}f}"
            table.add_row(creature, trainer, ms("fitness", 3), ms("forward_speed", 3),
                          ms("env_steps_per_s", 0), f"{t['mean_lr']['mean']:.2e}")
    Console().print(table)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps per training")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated training seeds")
    ap.add_argument("--creatures", default="quadruped,unimal:0",
                    help="comma-separated: quadruped, unimal:SEED (initial_pool's creature)")
    ap.add_argument("--trainers", default="darlei,rl_games", help="comma-separated subset")
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--horizon", type=int, default=32)
    ap.add_argument("--minibatch", type=int, default=8192)
    ap.add_argument("--cpu-bfloat16", choices=("auto", "on", "off"), default="auto",
                    help="darlei's ppo.cpu_bfloat16 (rl_games trains in float32 on the CPU)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" /
                    "bench_parity.json")
    args = ap.parse_args()
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
        trainers = [t for t in args.trainers.split(",") if t]
        bad = [t for t in trainers if t not in TRAINERS]
        if bad or not seeds:
            raise DarleiError(f"--trainers must be a subset of {','.join(TRAINERS)} and --seeds "
                              f"not empty (got {args.trainers!r}, {args.seeds!r})")
        config = parity_config(args.steps, args.envs, args.horizon, args.minibatch,
                               args.cpu_bfloat16)
        creatures = {name: creature_xml(name, config) for name in args.creatures.split(",")}
        version = require_rl_games() if "rl_games" in trainers else None
    except (DarleiError, ValueError) as e:
        print(f"darlei: error: {e}", file=sys.stderr)
        return 2
    runs: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    report: dict[str, Any] = {}
    for name, xml in creatures.items():
        for seed in seeds:
            order = trainers if seed % 2 == 0 else trainers[::-1]
            for trainer in order:
                print(f"{name} seed {seed}: {trainer}, {args.steps} env steps ...", flush=True)
                r = run_one(trainer, xml, config, seed)
                r.update(creature=name, seed=seed, trainer=trainer)
                print(f"  fitness {r['fitness']:.3f}  speed {r['forward_speed']:.3f} m/s  "
                      f"{r['env_steps_per_s']:,.0f} env steps/s  mean lr {r['mean_lr']:.2e}",
                      flush=True)
                runs.append(r)
                report = finite({
                    "benchmark": "parity", "env_steps": args.steps, "num_envs": args.envs,
                    "horizon": args.horizon, "minibatch": args.minibatch, "seeds": seeds,
                    "darlei_cpu_bfloat16": cpu_bfloat16(args.cpu_bfloat16, torch.device("cpu")),
                    "creatures": list(creatures), "fitness_window": config.train.fitness_window,
                    "runs": runs, "summary": aggregate(runs),
                    "wall_s": time.perf_counter() - t0,
                    "versions": {"torch": torch.__version__, "rl_games": version,
                                 "python": platform.python_version(),
                                 "torch_threads": config.train.torch_threads or os.cpu_count(),
                                 "cpus": os.cpu_count()}})
                write_json(args.out, report)
    print_summary(report["summary"])
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

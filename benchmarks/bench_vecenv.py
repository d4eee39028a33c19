"""Env steps/s of the gymnasium VectorEnv against the batched task alone; writes JSON.

Both are built from the same config (`darlei.envs.build.build_task`), body, env count and seed,
and step the same pre-drawn random actions (the task gets them as torch tensors, the
VectorEnv as NumPy arrays); the repeats interleave the two, alternating which goes first, so
other load on the machine falls on both alike. The goal: the VectorEnv within 10 % of the task
alone (ratio >= 0.9). The VectorEnv autoresets as the task does (SAME_STEP) unless
`--autoreset` says otherwise (benchmarks/bench_autoreset.py compares the modes). Usage:

    python benchmarks/bench_vecenv.py [--envs 256] [--steps 200] [--repeats 6] [--model FILE]
                                      [--world flat] [--autoreset same_step]
                                      [--out benchmarks/results/bench_vecenv.json]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from darlei.bench.sim import machine
from darlei.envs import make_vec_env
from darlei.envs.build import build_task
from darlei.io import write_json
from darlei.seeding import rng


def timed(step, actions) -> tuple[float, float]:
    """(wall seconds, process CPU seconds: every thread, MuJoCo's pool too) of the steps."""
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        step(a)
    return time.perf_counter() - t0, time.process_time() - c0


class TimedTask:
    """The env's real task, adding up the wall time spent inside its `step`: what the
    VectorEnv adds is the rest of `env.step` (less sensitive to other load than a ratio)."""

    def __init__(self, task) -> None:
        self.task, self.inside = task, 0.0

    def __getattr__(self, name: str):
        return getattr(self.task, name)

    def step(self, actions, **modes):
        t0 = time.perf_counter()
        out = self.task.step(actions, **modes)
        self.inside += time.perf_counter() - t0
        return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=200, help="control steps per repeat")
    ap.add_argument("--repeats", type=int, default=6)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--model", type=Path, default=None, help="MJCF or genome JSON file")
    ap.add_argument("--world", default="flat")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--autoreset", default="same_step", choices=("next_step", "same_step"))
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_vecenv.json"))
    args = ap.parse_args(argv)
    env = make_vec_env(args.model, args.envs, args.world, seed=args.seed,
                       autoreset_mode=args.autoreset)
    task = build_task(env.xml, env.config, args.seed)
    shape = (args.warmup + args.steps, *env.action_space.shape)
    acts = rng(args.seed, "bench", "vecenv").uniform(-1, 1, shape).astype(np.float32)
    warm, run = acts[:args.warmup], acts[args.warmup:]
    run_t = [torch.from_numpy(a) for a in run]
    env.reset(seed=args.seed)
    task.reset()
    timed(env.step, warm)
    timed(task.step, [torch.from_numpy(a) for a in warm])
    env.task = timed_task = TimedTask(env.task)
    rates: dict[str, list[float]] = {"task": [], "vecenv": []}
    added: list[float] = []  # seconds per env.step outside the task's step
    cpu: dict[str, list[float]] = {"task": [], "vecenv": []}
    n = args.steps * args.envs
    for r in range(args.repeats):
        order = ("task", "vecenv") if r % 2 == 0 else ("vecenv", "task")
        for kind in order:
            timed_task.inside = 0.0
            wall, cpu_s = timed(task.step, run_t) if kind == "task" else timed(env.step, run)
            if kind == "vecenv":
                added.append((wall - timed_task.inside) / args.steps)
            rates[kind].append(n / wall)
            cpu[kind].append(n / cpu_s)
            print(f"repeat {r} {kind:>6}: {rates[kind][-1]:,.0f} env steps/s, "
                  f"{cpu[kind][-1]:,.0f} per CPU-second", file=sys.stderr)
    env.task = timed_task.task
    env.close()
    task.close()
    ratios = [v / t for v, t in zip(rates["vecenv"], rates["task"], strict=True)]
    cpu_ratios = [v / t for v, t in zip(cpu["vecenv"], cpu["task"], strict=True)]
    task_med, vec_med = statistics.median(rates["task"]), statistics.median(rates["vecenv"])
    result = {
        "model": args.model.stem if args.model else "quadruped", "world": args.world,
        "autoreset_mode": env.mode.name,
        "num_envs": args.envs, "steps_per_repeat": args.steps, "repeats": args.repeats,
        "task_env_steps_per_s": rates["task"], "vecenv_env_steps_per_s": rates["vecenv"],
        "task_median": task_med, "vecenv_median": vec_med, "ratio_of_medians": vec_med / task_med,
        "ratio_per_repeat": ratios, "ratio_median": statistics.median(ratios),
        "task_env_steps_per_cpu_s": cpu["task"], "vecenv_env_steps_per_cpu_s": cpu["vecenv"],
        "cpu_ratio_per_repeat": cpu_ratios, "cpu_ratio_median": statistics.median(cpu_ratios),
        "added_us_per_step": [a * 1e6 for a in added],
        "added_us_per_step_median": statistics.median(added) * 1e6,
        "added_fraction_of_task_step": statistics.median(added) * task_med / args.envs,
        "meets_target": statistics.median(ratios) >= 0.9,
        "machine": machine(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    print(f"task {task_med:,.0f}  vecenv {vec_med:,.0f} env steps/s  ratio "
          f"{result['ratio_median']:.3f} (median of {args.repeats} interleaved repeats; per "
          f"CPU-second {result['cpu_ratio_median']:.3f}); the VectorEnv adds "
          f"{result['added_us_per_step_median']:.0f} us per step "
          f"({result['added_fraction_of_task_step']:.2%} of the task's step)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

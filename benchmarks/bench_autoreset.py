"""Env steps/s of the VectorEnv in gymnasium's NEXT_STEP autoreset mode against SAME_STEP; JSON.

NEXT_STEP (gymnasium's default, and darlei's) spends one step per ended episode on the reset
(that env's physics step is void); SAME_STEP resets inside the step that ends it. Both envs
are built from the same config, body, env count and seed and step the same pre-drawn random
actions; the repeats interleave them, alternating which goes first, so other load on the
machine falls on both alike. `--episode-length` shortens episodes to weigh the resets more
(the demo preset's are 1000 steps; random actions also make creatures fall). NEXT_STEP stays
the default while it costs at most 3 % of SAME_STEP's env steps/s (`meets_target`). Usage:

    python benchmarks/bench_autoreset.py [--envs 256] [--steps 200] [--repeats 6]
        [--episode-length N] [--model FILE] [--world flat]
        [--out benchmarks/results/bench_autoreset.json]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from darlei.bench.sim import machine
from darlei.envs import make_vec_env
from darlei.io import write_json
from darlei.seeding import rng

MODES = ("next_step", "same_step")
TARGET = 0.03
"""The largest fraction of SAME_STEP's env steps/s that NEXT_STEP may cost."""


def timed(env, actions) -> tuple[float, float, int]:
    """(wall seconds, process CPU seconds, episodes ended) of stepping `env` through `actions`."""
    ended = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        ended += int(np.count_nonzero(term | trunc))
    return time.perf_counter() - t0, time.process_time() - c0, ended


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=200, help="control steps per repeat")
    ap.add_argument("--repeats", type=int, default=6)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--episode-length", type=int, default=None,
                    help="task.episode_length (default: the demo preset's)")
    ap.add_argument("--model", type=Path, default=None, help="MJCF or genome JSON file")
    ap.add_argument("--world", default="flat")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_autoreset.json"))
    args = ap.parse_args(argv)
    over = [] if args.episode_length is None else [f"task.episode_length={args.episode_length}"]
    envs = {m: make_vec_env(args.model, args.envs, args.world, overrides=over, seed=args.seed,
                            autoreset_mode=m) for m in MODES}
    shape = (args.warmup + args.steps, *envs[MODES[0]].action_space.shape)
    acts = rng(args.seed, "bench", "autoreset").uniform(-1, 1, shape).astype(np.float32)
    for env in envs.values():
        env.reset(seed=args.seed)
        timed(env, acts[:args.warmup])
    rates: dict[str, list[float]] = {m: [] for m in MODES}
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    ends: dict[str, list[int]] = {m: [] for m in MODES}
    n = args.steps * args.envs
    for r in range(args.repeats):
        for mode in MODES if r % 2 == 0 else MODES[::-1]:
            wall, cpu_s, ended = timed(envs[mode], acts[args.warmup:])
            rates[mode].append(n / wall)
            cpu[mode].append(n / cpu_s)
            ends[mode].append(ended)
            print(f"repeat {r} {mode:>9}: {rates[mode][-1]:,.0f} env steps/s, "
                  f"{cpu[mode][-1]:,.0f} per CPU-second, {ended} episodes ended",
                  file=sys.stderr)
    episode_length = envs[MODES[0]].config.task.episode_length
    for env in envs.values():
        env.close()
    ratios = [a / b for a, b in zip(rates["next_step"], rates["same_step"], strict=True)]
    cpu_ratios = [a / b for a, b in zip(cpu["next_step"], cpu["same_step"], strict=True)]
    ratio, cpu_ratio = statistics.median(ratios), statistics.median(cpu_ratios)
    result = {
        "model": args.model.stem if args.model else "quadruped", "world": args.world,
        "num_envs": args.envs, "episode_length": episode_length,
        "steps_per_repeat": args.steps, "repeats": args.repeats,
        "env_steps_per_s": rates, "env_steps_per_cpu_s": cpu, "episodes_ended": ends,
        "median_env_steps_per_s": {m: statistics.median(v) for m, v in rates.items()},
        "ratio_per_repeat": ratios, "ratio_median": ratio,
        "cpu_ratio_per_repeat": cpu_ratios, "cpu_ratio_median": cpu_ratio,
        "next_step_cost": 1.0 - ratio, "next_step_cost_per_cpu_s": 1.0 - cpu_ratio,
        "target_cost": TARGET, "meets_target": 1.0 - ratio <= TARGET,
        "machine": machine(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    med = result["median_env_steps_per_s"]
    print(f"next_step {med['next_step']:,.0f}  same_step {med['same_step']:,.0f} env steps/s: "
          f"NEXT_STEP costs {1 - ratio:+.1%} (median of {args.repeats} interleaved repeats; per "
          f"CPU-second {1 - cpu_ratio:+.1%}; target at most {TARGET:.0%})")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

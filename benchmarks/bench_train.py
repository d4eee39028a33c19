"""Our PPO vs Stable-Baselines3 PPO on the bundled quadruped: throughput, fitness, overhead.

Same code as `darlei bench train`; writes the JSON report to benchmarks/results/bench_train.json
(or --out). Run: python benchmarks/bench_train.py [--steps N] [--envs M] [--horizon H].
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch is imported (see docs)

import argparse  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402

from darlei.bench.train import print_report, run_bench  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--horizon", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vec-env", default="auto", choices=["auto", "dummy", "subproc"])
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parent / "results" / "bench_train.json")
    args = ap.parse_args()
    report = run_bench(steps=args.steps, envs=args.envs, horizon=args.horizon, seed=args.seed,
                       progress=True, vec_env=args.vec_env)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print_report(report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

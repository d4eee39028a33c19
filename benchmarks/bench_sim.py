"""Batched-task throughput vs. the MuJoCo ceiling and a gymnasium peer; writes JSON.

The same code as `darlei bench sim` (darlei.bench.sim). Usage:

    python benchmarks/bench_sim.py [--envs 256,1024,4096] [--seconds 5] [--repeats 1]
                                   [--model FILE]
                                   [--out benchmarks/results/bench_sim.json]

Run it on a quiet machine: other jobs on the cores lower the task and the ceiling unevenly.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from darlei.bench.sim import bench_sim, format_table
from darlei.cli.sim import parse_counts
from darlei.config import TaskConfig
from darlei.tasks.body import quadruped_xml


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", default="256,1024,4096")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--peer-envs", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=1, help="interleaved runs per N (median)")
    ap.add_argument("--model", type=Path, default=None, help="MJCF file (default: quadruped)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_sim.json"))
    args = ap.parse_args(argv)
    xml = args.model.read_text() if args.model else quadruped_xml()
    result = bench_sim(xml, TaskConfig(), parse_counts(args.envs), seconds=args.seconds,
                       peer_envs=args.peer_envs, repeats=max(1, args.repeats),
                       progress=lambda msg: print(f"measuring {msg}", file=sys.stderr))
    result["model"] = args.model.stem if args.model else "quadruped"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for row in format_table(result):
        print("  ".join(f"{c:>14}" for c in row))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

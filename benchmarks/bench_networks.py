"""The policy networks side by side (issue #28's cost on a laptop): MLP and limbs on the bundled
quadruped and on a 7-limb UNIMAL of the paper's population, at the `population` preset's batch.

Same code as `darlei bench train --networks mlp,limbs`; one training thread each, as each of the
2 workers of an evolution on 2 cores. Pause anything else on the machine first (the background
queue: `python benchmarks/exp_repeats.py pause`). Writes benchmarks/results/bench_networks.json:

    python benchmarks/bench_networks.py [--repeats 3] [--steps 100000] [--set ppo.limbs.width=48]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch is imported (see docs)

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

from darlei.bench.networks import print_network_report, run_network_bench  # noqa: E402

UNIMAL = "g0015"
"""A 7-limb creature of the paper's initial population (seed 0): the median is about 5."""


def unimal_file(folder: Path) -> Path:
    from darlei import config as cfg
    from darlei.morphology.mjcf import to_xml
    from darlei.morphology.sample import initial_pool

    morphology = cfg.preset("population").morphology
    body = next(g for g in initial_pool(morphology, 100, 0) if g.id == UNIMAL)
    path = folder / f"{UNIMAL}.xml"
    path.write_text(to_xml(body, morphology))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=None, help="default: the preset's 100k")
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parent / "results" / "bench_networks.json")
    args = ap.parse_args()
    reports = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, model in (("quadruped", None), (UNIMAL, unimal_file(Path(tmp)))):
            reports[name] = run_network_bench(("mlp", "limbs"), model=model, steps=args.steps,
                                              repeats=args.repeats, sets=tuple(args.sets),
                                              progress=True)
            print_network_report(reports[name])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(reports, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

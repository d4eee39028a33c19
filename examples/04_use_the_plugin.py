"""Train a creature in a world that a separate package adds: examples/04_world_plugin.

Shows the other side of a plugin: nothing here imports it. Once the package is installed
(`pip install ./examples/04_world_plugin`), its entry point in the group `darlei.worlds` makes
`hurdles` a name like darlei's own, so a config selects it with `task.world=hurdles` and sets
its knobs under `task.hurdles.<knob>`, and `darlei.WORLDS` lists it with its source. Without
the package installed the script says so and exits (status 0). Run:

    pip install ./examples/04_world_plugin
    python examples/04_use_the_plugin.py [--count 3] [--steps 100000] [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import darlei

SMALL = ["task.num_envs=32", "ppo.horizon=16", "ppo.minibatch_size=512",
         "train.total_steps=2048", "train.fitness_window=1024"]


def main(argv: list[str] | None = None) -> darlei.TrainResult | None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=3, help="hurdles (task.hurdles.count)")
    ap.add_argument("--steps", type=int, default=100_000, help="env steps to train")
    ap.add_argument("--body", type=Path, default=None, help="MJCF or genome JSON (quadruped)")
    ap.add_argument("--out", type=Path, default=Path("examples-out/04"))
    ap.add_argument("--small", action="store_true", help="2048 env steps on 32 envs")
    args = ap.parse_args(argv)
    if "hurdles" not in darlei.WORLDS:
        print("skipped: the hurdles world is not installed; run "
              "`pip install ./examples/04_world_plugin` first", file=sys.stderr)
        return None
    entry = darlei.WORLDS.get("hurdles")
    print(f"world {entry.name!r} from {entry.source}: {entry.summary}")

    budget = SMALL if args.small else [f"train.total_steps={args.steps}",
                                       f"train.fitness_window={args.steps // 4}"]
    config = darlei.make_config(overrides=[
        *budget, "train.device=cpu", "task.world=hurdles", f"task.hurdles.count={args.count}",
        "task.hurdles.height=0.05"])
    print("its options:", config.task.world_options)
    result = darlei.train(args.body, config, out=args.out)
    print(f"fitness {result.fitness:.3f}, forward speed {result.forward_speed:.3f} m/s after "
          f"{result.env_steps} env steps; the rest in {args.out}")
    return result


if __name__ == "__main__":
    main()

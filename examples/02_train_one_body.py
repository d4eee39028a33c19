"""Train one creature with darlei's PPO and plot its learning curve.

Shows `darlei.train`: a body (the packaged quadruped, or any MJCF or genome JSON file such as
the ones example 01 writes), a config built by `darlei.make_config` with dotted overrides, and
an `out` folder where the training writes model.xml, checkpoint.pt, curve.json (one record per
PPO update), result.json and TensorBoard logs. The returned `TrainResult` holds the agent's
fitness and throughput; curve.json is plotted with matplotlib to curve.png. The default is a
real training (200k env steps, a few minutes on a CPU); `--small` is a seconds-long smoke run:

    python examples/02_train_one_body.py [--body FILE] [--steps 200000] [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402

import darlei  # noqa: E402

SMALL = ["task.num_envs=32", "ppo.horizon=16", "ppo.minibatch_size=512",
         "train.total_steps=2048", "train.fitness_window=1024"]
"""A few thousand env steps on 32 envs: what the tests run."""


def main(argv: list[str] | None = None) -> darlei.TrainResult:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--body", type=Path, default=None, help="MJCF or genome JSON (quadruped)")
    ap.add_argument("--steps", type=int, default=200_000, help="env steps to train")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("examples-out/02"))
    ap.add_argument("--small", action="store_true", help="2048 env steps on 32 envs")
    args = ap.parse_args(argv)
    overrides = SMALL if args.small else [f"train.total_steps={args.steps}",
                                          f"train.fitness_window={args.steps // 4}"]
    config = darlei.make_config(overrides=[*overrides, "train.device=cpu"])

    result = darlei.train(args.body, config, seed=args.seed, out=args.out, progress=True)
    print(f"fitness {result.fitness:.3f} ({result.fitness_key}) after {result.env_steps} env "
          f"steps, {result.env_steps_per_s:.0f} steps/s, forward speed "
          f"{result.forward_speed:.3f} m/s")

    curve = json.loads((args.out / "curve.json").read_text())  # result.curve holds it too
    steps = [row["env_steps"] for row in curve]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    top.plot(steps, [row["fitness"] for row in curve])
    top.set_ylabel("fitness (mean reward / step)")
    bottom.plot(steps, [row["mean_episode_length"] for row in curve])
    bottom.set_ylabel("mean episode length")
    bottom.set_xlabel("env steps")
    top.set_title(f"learning curve ({args.body.name if args.body else 'quadruped'})")
    fig.tight_layout()
    fig.savefig(args.out / "curve.png", dpi=100)
    print(f"curve.png, checkpoint.pt and the rest in {args.out}")
    return result


if __name__ == "__main__":
    main()

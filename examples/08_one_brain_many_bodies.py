"""Train one brain on several bodies at once, then drive a body it has never seen.

Shows the network over limb tokens (`ppo.network=limbs`): one set of weights that takes any
body, so `darlei.train_brain` trains it on several UNIMALs of different sizes in one shared
batch (every PPO update learns from all of them). `darlei.zero_shot` then measures what that
brain does, without any learning, on each training body and on unseen ones, beside an
untrained brain on the same bodies; and `darlei.train(..., init=)` fine-tunes it on an unseen
body, beside a training of that body from scratch with the same budget. The default is a real
run (5 bodies x 128 envs, 1M env steps together, then 100k-step trainings: about 15 minutes
on 2 CPU cores); `--small` is a seconds-long smoke run:

    python examples/08_one_brain_many_bodies.py [--bodies 5] [--steps 1000000] [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import darlei

SMALL = ["task.num_envs=16", "ppo.horizon=16", "ppo.minibatch_size=256",
         "train.total_steps=2048", "train.fitness_window=1024"]
"""A few thousand env steps on 16 envs a body: what the tests run."""


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=5, help="bodies the brain trains on")
    ap.add_argument("--unseen", type=int, default=2, help="bodies it never trains on")
    ap.add_argument("--steps", type=int, default=1_000_000,
                    help="env steps of the shared training (all bodies together)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("examples-out/08"))
    ap.add_argument("--small", action="store_true",
                    help="2048 env steps on 16 envs a body, 2 bodies and 1 unseen")
    args = ap.parse_args(argv)
    if args.small:  # two bodies and one unseen: seconds
        args.bodies, args.unseen = 2, 1
    sizes = SMALL if args.small else [f"train.total_steps={args.steps}"]
    config = darlei.make_config("population", overrides=["ppo.network=limbs", *sizes,
                                                         "train.device=cpu"])
    bodies = darlei.sample(args.bodies + args.unseen, seed=args.seed + 1, config=config)
    seen, unseen = bodies[:args.bodies], bodies[args.bodies:]
    print("training bodies:", ", ".join(f"{g.id} ({g.num_limbs} limbs)" for g in seen))
    print("unseen bodies:  ", ", ".join(f"{g.id} ({g.num_limbs} limbs)" for g in unseen))

    brain = darlei.train_brain(seen, config, seed=args.seed, out=args.out / "brain",
                               progress=True)
    print(f"brain: {brain.env_steps:,} env steps at {brain.env_steps_per_s:,.0f}/s")
    # an untrained brain (the same network, no update) as the baseline of every zero-shot figure
    untrained = darlei.train_brain(seen, darlei.config.override(config, ["train.total_steps=1"]),
                                   seed=args.seed, out=args.out / "untrained")
    steps = 2048 if args.small else 16_384
    figures: dict[str, float] = {}
    for g in bodies:
        kind = "trained on" if g in seen else "unseen    "
        zs = darlei.zero_shot(brain.checkpoint, g, steps=steps)
        base = darlei.zero_shot(untrained.checkpoint, g, steps=steps)
        figures[g.id] = zs
        print(f"  {kind} {g.id}: zero-shot {zs:.3f} (untrained brain {base:.3f})")
    body = unseen[0]
    tuned = darlei.train(body, config, seed=args.seed, out=args.out / f"tuned-{body.id}",
                         init=brain.checkpoint)
    scratch = darlei.train(body, darlei.config.override(config, ["ppo.network=limbs"]),
                           seed=args.seed, out=args.out / f"scratch-{body.id}")
    print(f"{body.id} after {tuned.env_steps:,} env steps: from the brain {tuned.fitness:.3f}, "
          f"from scratch {scratch.fitness:.3f}")
    figures.update(tuned=tuned.fitness, scratch=scratch.fitness)
    print(f"the brain's checkpoint: {brain.checkpoint} (darlei play drives its first body)")
    return figures


if __name__ == "__main__":
    main()

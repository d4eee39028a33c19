"""Evolve a small population from Python, ranked by a fitness measure defined in this script.

Shows how a fitness measure is added: a function of what a training measured (forward_speed,
mean_episode_length, ...; darlei/rl/fitness.py lists them) and its own frozen config dataclass
(defaults, and checks in `__post_init__`), registered as a `darlei.Entry` in
`darlei.FITNESS`. The config then selects it with `train.fitness=steady_speed` and sets its
knobs under its name (`train.steady_speed.length_weight=...`), as YAML or `--set` would.
`darlei.evolve` runs the tournaments in worker processes (spawned: they import this script, so
the registration at the top level reaches them) and returns the `darlei.Run`; its best agents
are printed. Run it again and it resumes (or just reopens) the run in `--out`. Run:

    python examples/03_evolve_with_a_fitness_measure.py [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import darlei


@dataclass(frozen=True)
class SteadySpeedConfig:
    """Speed counts, and so does staying up: a creature that falls early ranks lower."""

    speed_weight: float = 1.0
    """Per m/s of forward speed."""
    length_weight: float = 0.002
    """Per env step of mean episode length."""

    def __post_init__(self) -> None:
        for name in ("speed_weight", "length_weight"):
            if getattr(self, name) < 0:
                raise darlei.ConfigError(f"train.steady_speed.{name} must be >= 0, "
                                         f"got {getattr(self, name)}")


def steady_speed(measures: dict[str, float], options: SteadySpeedConfig) -> float:
    return (options.speed_weight * measures["forward_speed"]
            + options.length_weight * measures["mean_episode_length"])


darlei.FITNESS.add(darlei.Entry("steady_speed", steady_speed,
                                "forward speed plus a bonus per step the creature stays up",
                                SteadySpeedConfig, source="examples/03"))

SMALL = ["evolution.population=3", "evolution.tournaments_per_generation=1",
         "evolution.generations=1", "task.num_envs=32", "ppo.horizon=16",
         "ppo.minibatch_size=512", "train.total_steps=1024", "train.fitness_window=512"]
"""4 agents of 1024 env steps each on 32 envs: what the tests run."""
REAL = ["evolution.population=8", "evolution.tournaments_per_generation=4",
        "evolution.generations=3", "train.total_steps=100_000", "train.fitness_window=50_000"]


def print_events():
    """An `on_progress` that prints each new event once (a snapshot comes after every event,
    and also when only a training's progress moved)."""
    last = [""]

    def show(snapshot) -> None:
        if snapshot.event and snapshot.event != last[0]:
            print(" ", snapshot.event)
            last[0] = snapshot.event
    return show


def main(argv: list[str] | None = None) -> darlei.Run:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("examples-out/03"))
    ap.add_argument("--small", action="store_true", help="4 agents, a few seconds each")
    args = ap.parse_args(argv)
    config = darlei.make_config(overrides=[
        *(SMALL if args.small else REAL), "train.device=cpu", "evolution.workers=2",
        "train.fitness=steady_speed", "train.steady_speed.length_weight=0.005"])
    print("fitness options:", config.train.fitness_options)

    run_dir = args.out / "run"
    run = darlei.evolve(run_dir, config, resume=run_dir.exists(),
                        on_progress=print_events())
    print(run.status())
    for agent in run.best(3):
        r = agent.result
        print(f"{agent.id}: fitness {agent.fitness:.3f} = speed {r.forward_speed:.3f} m/s, "
              f"episodes {r.mean_episode_length:.0f} steps (generation {agent.generation}, "
              f"parent {agent.parent_id})")
    return run


if __name__ == "__main__":
    main()

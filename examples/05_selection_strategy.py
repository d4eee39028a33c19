"""Evolve with a parent-selection strategy defined in this script: Boltzmann (softmax) selection.

Shows how a strategy is added: a function `(pool, rng, evolution_config) -> parent` that picks
from `pool.window` (the agents selectable now, as stored) with the keyed random stream `rng`
it is given, so a resumed run makes the same choices, plus its own frozen config dataclass;
registered as a `darlei.Entry` in `darlei.SELECTIONS`, selected with
`evolution.selection=boltzmann` and tuned with `evolution.boltzmann.temperature=...`. The
strategy runs in the engine's process, so registering it here is enough. Each child is printed
with its parent. Run:

    python examples/05_selection_strategy.py [--temperature 0.05] [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import darlei


@dataclass(frozen=True)
class BoltzmannConfig:
    temperature: float = 0.05
    """Fitness units: low picks the fittest almost always, high picks almost uniformly."""

    def __post_init__(self) -> None:
        if not self.temperature > 0:
            raise darlei.ConfigError("evolution.boltzmann.temperature must be > 0, "
                                     f"got {self.temperature}")


def boltzmann(pool, rng: np.random.Generator, ev) -> darlei.AgentRecord:
    """A parent drawn with probability proportional to exp(fitness / temperature)."""
    fitness = np.array([r.fitness if r.fitness is not None and math.isfinite(r.fitness)
                        else -np.inf for r in pool.window])
    if not np.isfinite(fitness).any():
        return pool.window[int(rng.integers(len(pool.window)))]
    weights = np.exp((fitness - fitness.max()) / ev.selection_options.temperature)
    return pool.window[int(rng.choice(len(weights), p=weights / weights.sum()))]


darlei.SELECTIONS.add(darlei.Entry("boltzmann", boltzmann,
                                   "a parent drawn by softmax of fitness / temperature",
                                   BoltzmannConfig, source="examples/05"))

SMALL = ["evolution.population=3", "evolution.tournaments_per_generation=1",
         "evolution.generations=1", "task.num_envs=32", "ppo.horizon=16",
         "ppo.minibatch_size=512", "train.total_steps=1024", "train.fitness_window=512"]
"""4 agents of 1024 env steps each on 32 envs: what the tests run."""
REAL = ["evolution.population=8", "evolution.tournaments_per_generation=4",
        "evolution.generations=3", "train.total_steps=100_000", "train.fitness_window=50_000"]


def shown(fitness: float | None) -> str:
    return "-" if fitness is None else f"{fitness:.3f}"  # None: the training failed


def main(argv: list[str] | None = None) -> darlei.Run:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--temperature", type=float, default=0.05)
    ap.add_argument("--out", type=Path, default=Path("examples-out/05"))
    ap.add_argument("--small", action="store_true", help="4 agents, a few seconds each")
    args = ap.parse_args(argv)
    config = darlei.make_config(overrides=[
        *(SMALL if args.small else REAL), "train.device=cpu", "evolution.workers=2",
        "evolution.selection=boltzmann", f"evolution.boltzmann.temperature={args.temperature}"])

    run_dir = args.out / "run"
    run = darlei.evolve(run_dir, config, resume=run_dir.exists())
    print(run.status(), "| selection:", run.config.evolution.selection_options)
    for child in run.agents:
        if child.parent_id is not None:
            parent = run.agent(child.parent_id)
            print(f"{child.id} (fitness {shown(child.fitness)}, {child.mutation}) from "
                  f"{parent.id} (fitness {shown(parent.fitness)})")
    for best in run.best():
        print(f"best: {best.id}, fitness {best.fitness:.3f}; the run is in {run_dir}")
    return run


if __name__ == "__main__":
    main()

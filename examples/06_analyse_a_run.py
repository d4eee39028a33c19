"""Open a finished evolution and make a figure of one's own from its records.

Shows `darlei.open_run` (it reads the store without writing, so it works on a running
evolution too), `Run.dataframe()` (one pandas row per agent: generation, parent, mutation,
status and every figure its training measured), `Run.best` and `Run.lineage`. The figure is
every agent's fitness against its generation, with the lineage of the best agent drawn
through it, saved to fitness.png; the table goes to agents.csv. Give a run with `--run DIR`
(a run that used a script's own fitness measure or strategy needs that script's registration
first: its stored config names them), or let the script evolve one in `--out`. Run:

    python examples/06_analyse_a_run.py [--run DIR] [--out DIR] [--small]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402

import darlei  # noqa: E402

SMALL = ["evolution.population=3", "evolution.tournaments_per_generation=1",
         "evolution.generations=1", "task.num_envs=32", "ppo.horizon=16",
         "ppo.minibatch_size=512", "train.total_steps=1024", "train.fitness_window=512"]
REAL = ["evolution.population=8", "evolution.tournaments_per_generation=4",
        "evolution.generations=3", "train.total_steps=100_000", "train.fitness_window=50_000"]


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=None, help="a run directory to analyse")
    ap.add_argument("--out", type=Path, default=Path("examples-out/06"))
    ap.add_argument("--small", action="store_true", help="evolve 4 tiny agents first")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    run_dir = args.run
    if run_dir is None:  # make one (or go on with the one made before)
        run_dir = args.out / "run"
        config = darlei.make_config(overrides=[*(SMALL if args.small else REAL),
                                               "train.device=cpu", "evolution.workers=2"])
        darlei.evolve(run_dir, config, resume=run_dir.exists())

    run = darlei.open_run(run_dir)
    print(run.status())
    df = run.dataframe()
    df.to_csv(args.out / "agents.csv")
    print(df[["generation", "parent_id", "mutation", "fitness", "forward_speed"]].to_string())
    print(df.groupby("generation")["fitness"].agg(["count", "mean", "max"]).to_string())

    fig, ax = plt.subplots(figsize=(6, 4))
    done = df[df["status"] == "done"]
    ax.scatter(done["generation"], done["fitness"], s=16, alpha=0.6, label="agents")
    best = run.best()
    if best:
        line = run.lineage(best[0].id)
        ax.plot([a.generation for a in line], [a.fitness for a in line], "o-", color="C3",
                label=f"lineage of the best ({best[0].id})")
        print("lineage of the best:", " -> ".join(f"{a.id} ({a.fitness:.3f})" for a in line))
    ax.set_xlabel("generation")
    ax.set_ylabel(f"fitness ({run.config.train.fitness})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "fitness.png", dpi=100)
    print(f"fitness.png and agents.csv in {args.out}")
    return args.out / "fitness.png"


if __name__ == "__main__":
    main()

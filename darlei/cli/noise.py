"""`darlei noise`: retrain chosen agents of a run with other seeds; their fitness spread."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from darlei.cli.common import MAX_SEEDS, MAX_WORKERS, batch_display
from darlei.cli.paths import check_run_dir
from darlei.formatting import number


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("noise")
    def noise_cmd(
        run_dir: Annotated[Path, typer.Argument(help="Run directory of `darlei evolve`.")],
        agents: Annotated[str, typer.Option(
            "--agents", help="best:K (the K fittest) or comma-separated agent ids.")] = "best:4",
        initial: Annotated[bool, typer.Option(
            "--initial", help="Choose among the initial population (generation 0) only: "
            "the bodies chance drew.")] = False,
        seeds: Annotated[int, typer.Option(
            "--seeds", max=MAX_SEEDS,
            help="Retrainings per agent, each with a seed of its own.")] = 2,
        workers: Annotated[int, typer.Option(
            "--workers", "-w", max=MAX_WORKERS, help="Concurrent trainings.")] = 1,
        json_: Annotated[bool, typer.Option(
            "--json", metavar="", help="Print the result as JSON.")] = False,
    ) -> None:
        """Retrain agents with other seeds (resumable): spread and tournament flip rate."""
        from darlei.analysis.noise import flip_rate, lottery_rate, spreads
        from darlei.experiments.noise import measure
        from darlei.store import retrains
        from darlei.store.db import Store

        check_run_dir(run_dir)
        with batch_display(json_, "noise") as (say, on_progress):
            chosen = measure(run_dir, agents, seeds, workers=workers, initial=initial, on_event=say,
                             on_progress=on_progress)
        with Store.open(run_dir, readonly=True) as store:
            spread = [s for s in spreads(store.agents(), retrains.read(store))
                      if s.agent_id in chosen]
            k = store.config().evolution.participants
        flips, luck = flip_rate(spread, k), lottery_rate(spread, k)
        if json_:
            typer.echo(json.dumps({
                "agents": [{"id": s.agent_id, "run_fitness": s.run_fitness,
                            "retrains": list(s.retrains), "mean": s.mean, "sd": s.sd}
                           for s in spread], "flip_rate": flips, "lottery_flip_rate": luck,
                "participants": k}))
            return
        for s in spread:
            others = ", ".join(number(f) for f in s.retrains)
            typer.echo(f"{s.agent_id:>8}  run {number(s.run_fitness)}  retrains {others}  "
                       f"mean {number(s.mean)} ± {number(s.sd)}")
        typer.echo(f"tournament flip rate among them: {number(flips, 2)} (how often a {k}-way "
                   "tournament's winner changes with another training of each); a lottery "
                   f"(fitness pure luck, these agents and trainings): {number(luck, 2)}")

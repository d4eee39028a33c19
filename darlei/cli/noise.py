"""`darlei noise`: retrain chosen agents of a run with other seeds; their fitness spread."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from darlei.cli.common import MAX_SEEDS, MAX_WORKERS
from darlei.cli.paths import check_run_dir
from darlei.formatting import number


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("noise")
    def noise_cmd(
        run_dir: Annotated[Path, typer.Argument(help="Run directory of `darlei evolve`.")],
        agents: Annotated[str, typer.Option(
            "--agents", help="best:K (the K fittest) or comma-separated agent ids.")] = "best:4",
        seeds: Annotated[int, typer.Option(
            "--seeds", max=MAX_SEEDS,
            help="Retrainings per agent, each with a seed of its own.")] = 2,
        workers: Annotated[int, typer.Option(
            "--workers", "-w", max=MAX_WORKERS, help="Concurrent trainings.")] = 1,
        json_: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
    ) -> None:
        """Retrain agents with other seeds (resumable): spread and tournament flip rate."""
        from darlei.analysis.noise import flip_rate, spreads
        from darlei.evolution.noise import measure
        from darlei.store import retrains
        from darlei.store.db import Store

        check_run_dir(run_dir)
        say = (lambda line: None) if json_ else (lambda line: typer.echo(f"  {line}", err=True))
        chosen = measure(run_dir, agents, seeds, workers=workers, on_event=say)
        with Store.open(run_dir, readonly=True) as store:
            spread = [s for s in spreads(store.agents(), retrains.read(store))
                      if s.agent_id in chosen]
        flips = flip_rate(spread)
        if json_:
            typer.echo(json.dumps({
                "agents": [{"id": s.agent_id, "run_fitness": s.run_fitness,
                            "retrains": list(s.retrains), "mean": s.mean, "sd": s.sd}
                           for s in spread], "flip_rate": flips}))
            return
        for s in spread:
            others = ", ".join(number(f) for f in s.retrains)
            typer.echo(f"{s.agent_id:>8}  run {number(s.run_fitness)}  retrains {others}  "
                       f"mean {number(s.mean)} ± {number(s.sd)}")
        typer.echo(f"tournament flip rate among them: {number(flips, 2)} (how often a "
                   "4-way tournament's winner changes with another training of each)")

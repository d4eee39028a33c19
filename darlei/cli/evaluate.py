"""`darlei evaluate`: train chosen agents of a run from scratch on evaluation tasks."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from darlei.cli.common import MAX_SEEDS, MAX_WORKERS, Interrupted, batch_display
from darlei.cli.paths import check_run_dir
from darlei.formatting import number


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("evaluate")
    def evaluate_cmd(
        run_dir: Annotated[Path, typer.Argument(help="Run directory of `darlei evolve`.")],
        steps: Annotated[str, typer.Option(
            "--steps", help="Env steps of each training (train.total_steps), e.g. 1e6.")],
        tasks: Annotated[str, typer.Option(
            "--tasks", help="Comma-separated tasks (task.world names), e.g. patrol,incline; "
            "default: DERL's eight evaluation tasks.")] = "",
        agents: Annotated[str, typer.Option(
            "--agents", help="best:K (the K fittest), last-generation, or comma-separated "
            "agent ids.")] = "best:3",
        seeds: Annotated[int, typer.Option(
            "--seeds", max=MAX_SEEDS,
            help="Trainings per agent and task, each with a seed of its own.")] = 2,
        workers: Annotated[int, typer.Option(
            "--workers", "-w", max=MAX_WORKERS, help="Concurrent trainings.")] = 1,
        json_: Annotated[bool, typer.Option(
            "--json", metavar="", help="No live display; print the result as JSON.")] = False,
    ) -> None:
        """Train agents from scratch on evaluation tasks (resumable): fitness and learning speed."""
        from darlei.analysis.evaluation import load, transfer
        from darlei.experiments.evaluate import (
            EvaluationInterrupted,
            evaluate,
            parse_steps,
            parse_tasks,
        )
        from darlei.store.db import Store

        if tasks.strip():
            names = parse_tasks(tasks)
        else:
            from darlei.worlds.registry import evaluation_tasks

            names = evaluation_tasks()
        budget = parse_steps(steps)
        check_run_dir(run_dir)
        with batch_display(json_, "evaluate") as (say, on_progress):
            try:
                keys = evaluate(run_dir, names, agents, budget, seeds, workers=workers,
                                on_event=say, on_progress=on_progress)
            except EvaluationInterrupted as e:
                raise Interrupted(
                    f"interrupted: {e.stored} of {e.total} evaluation trainings are stored; run "
                    "the same `darlei evaluate` again to train the rest") from None
        wanted = {k.key for k in keys}
        rows = [r for r in load(run_dir) if r.key in wanted]
        with Store.open(run_dir, readonly=True) as store:
            table = transfer(store.agents(), rows)
        if json_:
            typer.echo(json.dumps(_as_json(table)))
        else:
            _print(table)


def _as_json(table: Any) -> dict[str, Any]:
    from darlei.io import finite

    cells = []
    for a in table.agents:
        for column in table.columns:
            c = table.cell(a, column)
            if c is not None:
                cells.append({"agent": a, "task": c.task, "steps": c.steps,
                              "fitness": list(c.fitness), "auc": list(c.auc),
                              "fitness_mean": c.fitness_mean, "fitness_sd": c.fitness_sd,
                              "auc_mean": c.auc_mean, "auc_sd": c.auc_sd,
                              "failed": c.failed, "pending": c.pending})
    return finite({"agents": [{"id": a, "run_fitness": table.run_fitness.get(a)}
                              for a in table.agents],
                   "tasks": [{"task": t, "steps": s} for t, s in table.columns],
                   "cells": cells})


def _mean_sd(mean: float, sd: float) -> str:
    return number(mean) + ("" if math.isnan(sd) else f" ± {number(sd)}")


def _print(table: Any) -> None:
    for column in table.columns:
        task, steps = column
        typer.echo(f"{task}, {steps:,} env steps per training (fitness reached; learning speed: "
                   "area under the learning curve):")
        for a in table.agents:
            c = table.cell(a, column)
            if c is None:
                continue
            failed = f", {c.failed} failed" if c.failed else ""
            typer.echo(f"  {a:>8}  run {number(table.run_fitness.get(a))}  fitness "
                       f"{_mean_sd(c.fitness_mean, c.fitness_sd)}  auc "
                       f"{_mean_sd(c.auc_mean, c.auc_sd)}  ({_count(len(c.fitness), 'seed')}"
                       f"{failed})")


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")

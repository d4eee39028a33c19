"""`darlei evolve` (run or resume an evolution) and `darlei status` (summarize a run)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from darlei.cli.common import BACKEND_HELP, CONFIG_HELP, PRESET_HELP, SET_HELP, build_config
from darlei.errors import ConfigError


def parse_gpus(text: str | None) -> tuple[int, ...] | None:
    """'0,1' -> (0, 1); '' -> () (CPU); None -> None (not given)."""
    if text is None:
        return None
    try:
        gpus = tuple(int(p) for p in text.replace(" ", "").split(",") if p)
    except ValueError:
        raise ConfigError(f"--gpus {text!r} must be comma-separated GPU indices, e.g. 0,1") from None
    if any(g < 0 for g in gpus) or len(set(gpus)) != len(gpus):
        raise ConfigError(f"--gpus {text!r} must list distinct non-negative GPU indices")
    return gpus


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("evolve")
    def evolve_cmd(
        run_dir: Annotated[Path, typer.Option("--run-dir", "-o", help="Run directory (created).")],
        preset: Annotated[str | None, typer.Option(
            "--preset", "-p", help=PRESET_HELP + " Default: demo.")] = None,
        config: Annotated[Path | None, typer.Option("--config", "-c", help=CONFIG_HELP)] = None,
        set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
        workers: Annotated[int | None, typer.Option(
            "--workers", "-w", help="Concurrent trainings (evolution.workers).")] = None,
        seed: Annotated[int | None, typer.Option("--seed", help="Run seed (seed).")] = None,
        resume: Annotated[bool, typer.Option(
            "--resume", help="Finish the run already in --run-dir (its stored config).")] = False,
        gpus: Annotated[str | None, typer.Option(
            "--gpus", help="GPUs to place workers on, e.g. 0,1 (evolution.gpus).")] = None,
        workers_per_gpu: Annotated[int | None, typer.Option(
            "--workers-per-gpu", help="Workers per GPU (evolution.workers_per_gpu).")] = None,
        backend: Annotated[str | None, typer.Option("--backend", help=BACKEND_HELP)] = None,
        json_: Annotated[bool, typer.Option(
            "--json", help="No live display; print the final summary as JSON.")] = False,
    ) -> None:
        """Evolve a population: tournaments over an aging window, each child trained by PPO."""
        from darlei.evolution.engine import evolve
        from darlei.evolution.status import summarize

        execution: dict[str, Any] = {"workers": workers, "gpus": parse_gpus(gpus),
                                     "workers_per_gpu": workers_per_gpu}
        if resume:
            if (preset is not None or config is not None or set_ or seed is not None
                    or backend is not None):
                raise ConfigError("a resumed run keeps its stored config: only --workers, --gpus "
                                  "and --workers-per-gpu may be given with --resume")
            run_config = None
        else:
            run_config = build_config(preset or "demo", config, set_, seed=seed,
                                      task__backend=backend)
        if json_:
            evolve(run_dir, run_config, resume=resume, execution=execution)
        else:
            _evolve_live(run_dir, run_config, resume, execution)
        summary = summarize(run_dir)
        if json_:
            typer.echo(json.dumps(summary))
        else:
            _print_summary(summary)

    @app.command("status")
    def status_cmd(
        run_dir: Annotated[Path, typer.Argument(help="Run directory of `darlei evolve`.")],
        top: Annotated[int, typer.Option("--top", "-n", min=1, help="Best agents shown.")] = 5,
        json_: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    ) -> None:
        """Summarize a run (running or finished): counts, generation, best agents, lineage."""
        from darlei.evolution.status import summarize

        summary = summarize(run_dir, top=top)
        if json_:
            typer.echo(json.dumps(summary))
        else:
            _print_summary(summary)


def _evolve_live(run_dir: Path, run_config: Any, resume: bool, execution: dict[str, Any]) -> None:
    """Run the engine under a rich progress bar, printing each finished agent above it."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from darlei.evolution.engine import Snapshot, evolve

    console = Console(stderr=True)
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                        TextColumn("ETA"), TimeRemainingColumn(), console=console)
    task = progress.add_task("agents", total=None, info="")
    last = {"event": ""}

    def on_start(config: Any) -> None:
        ev = config.evolution
        console.print(f"[bold]darlei evolve[/] {run_dir}: P={ev.population} "
                      f"T={ev.tournaments_per_generation} generations={ev.generations} "
                      f"workers={len(ev.gpus) * ev.workers_per_gpu if ev.gpus else ev.workers}"
                      f" seed={config.seed} steps/agent={config.train.total_steps:,}")

    def on_progress(s: Snapshot) -> None:
        if s.event and s.event != last["event"] and " started on " not in s.event:
            progress.console.print(f"  {s.event}")
        last["event"] = s.event
        best = f"best {_fmt(s.best_fitness)} ({s.best_id})" if s.best_id else "best -"
        progress.update(task, total=s.total, completed=s.finished,
                        info=f"gen {s.generation}  running {s.running}  failed {s.failed}  {best}")

    with progress:
        try:
            evolve(run_dir, run_config, resume=resume, execution=execution,
                   on_progress=on_progress, on_start=on_start)
        except KeyboardInterrupt:
            progress.stop()
            console.print(f"darlei: interrupted; finish the run with "
                          f"`darlei evolve --resume --run-dir {run_dir}`")
            raise typer.Exit(130) from None


def _print_summary(s: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    c = s["counts"]
    state = "running" if s["engine_running"] else "not running"
    console.print(f"[bold]{s['run_dir']}[/] (seed {s['seed']}, engine {state}): "
                  f"{c['done']} done, {c['failed']} failed, {c['running']} running, "
                  f"{c['pending']} pending of {s['total']} agents; generation "
                  f"{s['generation']} of {s['generations']}")
    if s["mean_train_s"] is not None:
        per = s["wall_per_agent_per_worker_s"]
        console.print(f"training {s['mean_train_s']:.1f} s per agent; wall clock "
                      f"{(s['wall_s'] or 0) / 60:.1f} min, {(per or 0) / 60:.2f} min per agent "
                      f"per worker ({s['workers']} workers)")
    gens = Table(title="generations")
    for col in ("generation", "agents", "done", "failed", "best fitness"):
        gens.add_column(col, justify="right")
    for g in s["per_generation"]:
        gens.add_row(str(g["generation"]), str(g["agents"]), str(g["done"]), str(g["failed"]),
                     _fmt(g["best_fitness"]))
    console.print(gens)
    if s["best"]:
        best = Table(title="best agents")
        for col in ("id", "fitness", "speed m/s", "return", "gen", "lineage (to the ancestor)"):
            best.add_column(col)
        for b in s["best"]:
            best.add_row(b["id"], _fmt(b["fitness"]), _fmt(b["forward_speed"]),
                         _fmt(b["mean_return"], 1), str(b["generation"]),
                         " <- ".join(b["lineage"]))
        console.print(best)
    for f in s["failures"][:10]:
        console.print(f"[red]failed[/] {f['id']}: {f['failure']}")
    if len(s["failures"]) > 10:
        console.print(f"... and {len(s['failures']) - 10} more failures (see --json)")

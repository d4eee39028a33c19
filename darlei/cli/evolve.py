"""`darlei evolve` (run or resume an evolution) and `darlei status` (summarize a run)."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Annotated, Any

import typer

from darlei import config as cfg
from darlei.cli.common import (
    BACKEND_HELP,
    CONFIG_HELP,
    PRESET_HELP,
    SET_HELP,
    build_config,
    check_sizes,
    parse_ints,
)
from darlei.cli.paths import Output, check_outputs, check_run_dir
from darlei.errors import ConfigError
from darlei.formatting import number


def parse_gpus(text: str | None) -> tuple[int, ...] | None:
    """'0,1' -> (0, 1); '' -> () (CPU); None -> None (not given)."""
    if text is None:
        return None
    return parse_ints(text, "--gpus", low=0, distinct=True, non_empty=False)


def resume_conflict(stored: cfg.RunConfig, given: cfg.RunConfig,
                    ignore: Collection[str] = ()) -> str | None:
    """Why `given` (built from a --resume command line) cannot resume `stored`, or None.

    The first field that differs, `ignore` (the execution fields) aside, is named with the
    stored and the given value.
    """
    diff = cfg.first_difference(stored, given, ignore)
    if diff is None:
        return None
    path, was, now = diff
    return f"--resume: {path} is {cfg.show(was)} in the stored run, {cfg.show(now)} given"


def named_paths(sets: list[str] | None, config_file: Path | None,
                options: dict[str, object]) -> set[str]:
    """The dotted config paths a command line names: --set keys, the file's keys, and the
    dedicated options given (`options` maps paths, dots as '__', to values or None)."""
    paths = {cfg.parse_assignment(s)[0] for s in sets or []}
    paths |= {k.replace("__", ".") for k, v in options.items() if v is not None}

    def walk(data: dict[Any, Any], prefix: str) -> None:
        for key, value in data.items():
            paths.add(f"{prefix}{key}")
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")

    if config_file is not None:
        walk(cfg.load_yaml_dict(config_file), "")
    return paths


def _check_gpus(gpus: tuple[int, ...]) -> None:
    """GPU placement needs CUDA here: refuse now rather than fail every agent in its worker."""
    if not gpus:
        return
    import torch

    if not torch.cuda.is_available():
        raise ConfigError(f"evolution.gpus is {cfg.show(gpus)} but torch sees no CUDA GPU here "
                          "(run on the CPU: --gpus '')")
    count = torch.cuda.device_count()
    if "CUDA_VISIBLE_DEVICES" not in os.environ and max(gpus) >= count:
        raise ConfigError(f"evolution.gpus is {cfg.show(gpus)} but this machine has {count} "
                          f"GPU{'s' if count != 1 else ''} (indices 0 to {count - 1})")




def stored_executor(records: Collection[Any]) -> str:
    """The executor a resumed run goes on with when --executor is not given: local, unless
    the run trained on Ray, which is refused (a local resume would carry on silently on this
    machine's cores, a cluster's run on one machine)."""
    ray = next((r.worker for r in records if (r.worker or "").startswith("ray:")), None)
    if ray is None:
        return "local"
    raise ConfigError(f"this run trained on Ray (e.g. on {ray}): resume it with --executor ray "
                      "(and --ray-address ADDR for its cluster), or with --executor local to go "
                      "on with worker processes on this machine")


def pick_executor(executor: str, ray_address: str | None,
                  gpus: str | None) -> Callable[[cfg.RunConfig], Any]:
    """The `make_executor` of `evolve` for the command line's --executor and --ray-address
    (`darlei.api.executor_factory`), checked before anything runs.

    With Ray, evolution.workers (--workers) caps the slots and the cluster may offer fewer;
    Ray places GPU trainings itself, so --gpus (this machine's GPU indices) does not apply and
    --workers-per-gpu does.
    """
    from darlei.api import executor_factory

    if executor == "ray" and gpus is not None:
        raise ConfigError("--gpus picks GPUs of this machine; with --executor ray, Ray places "
                          "trainings on the cluster's GPUs (give --workers-per-gpu only)")
    return executor_factory(executor, ray_address)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("evolve")
    def evolve_cmd(
        run_dir: Annotated[Path, typer.Option("--run-dir", "-o", help="Run directory (created).")],
        preset: Annotated[str | None, typer.Option(
            "--preset", "-p", help=PRESET_HELP)] = None,
        config: Annotated[Path | None, typer.Option("--config", "-c", help=CONFIG_HELP)] = None,
        set_: Annotated[list[str] | None, typer.Option("--set", help=SET_HELP)] = None,
        workers: Annotated[int | None, typer.Option(
            "--workers", "-w", help="Concurrent trainings (evolution.workers).")] = None,
        seed: Annotated[int | None, typer.Option("--seed", help="Run seed (seed).")] = None,
        resume: Annotated[bool, typer.Option(
            "--resume", metavar="", help="Finish the run already in --run-dir with its stored "
            "config; the other options may repeat the run's own values, and may change only "
            "evolution.workers, gpus, workers_per_gpu, max_retries and job_timeout_s.")] = False,
        gpus: Annotated[str | None, typer.Option(
            "--gpus", help="GPUs to place workers on, e.g. 0,1 (evolution.gpus).")] = None,
        workers_per_gpu: Annotated[int | None, typer.Option(
            "--workers-per-gpu", help="Workers per GPU (evolution.workers_per_gpu).")] = None,
        backend: Annotated[str | None, typer.Option("--backend", help=BACKEND_HELP)] = None,
        executor: Annotated[str | None, typer.Option(
            "--executor", help="Where trainings run: local (worker processes here) or ray (a "
            "Ray cluster; see docs/cluster.md). Default local; a resumed run that trained on "
            "Ray needs it named.")] = None,
        ray_address: Annotated[str | None, typer.Option(
            "--ray-address", help="Ray cluster to join, e.g. HEAD:6379 or auto (--executor "
            "ray; default: start a local Ray instance).")] = None,
        json_: Annotated[bool, typer.Option(
            "--json", metavar="",
            help="No live display; print the final summary as JSON.")] = False,
    ) -> None:
        """Evolve a population: tournaments over an aging window, each child trained by PPO."""
        from darlei import api
        from darlei.evolution.engine import EXECUTION_FIELDS
        from darlei.evolution.status import summarize
        from darlei.store.db import Store

        if resume:
            check_run_dir(run_dir, "--run-dir")
        else:
            check_outputs(Output(run_dir, "dir", "--run-dir"))
            Store.require(run_dir, new=True, resume_hint="--resume")
        options: dict[str, object] = {
            "seed": seed, "task__backend": backend, "evolution__workers": workers,
            "evolution__gpus": parse_gpus(gpus), "evolution__workers_per_gpu": workers_per_gpu}
        execution: dict[str, Any] = {}
        if resume:  # every check before the engine touches the run
            with Store.open(run_dir, readonly=True) as store:
                stored = store.config()
                executor = executor or stored_executor(store.agents())
            base = stored if preset is None and config is None else None
            given = build_config(preset, config, set_, base=base, **options)
            conflict = resume_conflict(stored, given,
                                       {f"evolution.{n}" for n in EXECUTION_FIELDS})
            if conflict is not None:
                raise ConfigError(conflict)
            named = named_paths(set_, config, options)
            execution = {n: getattr(given.evolution, n) for n in EXECUTION_FIELDS
                         if f"evolution.{n}" in named or "evolution" in named}
            if executor == "local":
                _check_gpus(execution.get("gpus", stored.evolution.gpus))
            run_config = None
        else:
            executor = executor or "local"
            run_config = build_config(preset, config, set_, **options)
            ev = run_config.evolution
            check_sizes(run_config, len(ev.gpus) * ev.workers_per_gpu if ev.gpus else ev.workers)
            if executor == "local":
                _check_gpus(run_config.evolution.gpus)
        pick_executor(executor, ray_address, gpus)  # every check before the engine starts
        if json_:
            api.evolve(run_dir, run_config, resume=resume, executor=executor,
                       ray_address=ray_address, execution=execution, progress=False)
        else:
            _evolve_live(run_dir, run_config, resume, execution, executor, ray_address)
        summary = summarize(run_dir)
        if json_:
            typer.echo(json.dumps(summary))
        else:
            _print_summary(summary)

    @app.command("status")
    def status_cmd(
        run_dir: Annotated[Path, typer.Argument(help="Run directory of `darlei evolve`.")],
        top: Annotated[int, typer.Option("--top", "-n", min=1, help="Best agents shown.")] = 5,
        json_: Annotated[bool, typer.Option(
            "--json", metavar="", help="Print the summary as JSON.")] = False,
    ) -> None:
        """Summarize a run (running or finished): counts, generation, best agents, lineage."""
        from darlei.evolution.status import summarize

        summary = summarize(run_dir, top=top)
        if json_:
            typer.echo(json.dumps(summary))
        else:
            _print_summary(summary)


GPU_SIZED_ENVS = 4096
"""Envs per creature from which a run without GPUs gets a note at the start (the paper's 8192)."""


def _evolve_live(run_dir: Path, run_config: Any, resume: bool, execution: dict[str, Any],
                 executor: str = "local", ray_address: str | None = None) -> None:
    """Run the engine under a live display: a bar of env steps with the throughput and an ETA,
    each finished agent printed above it. Without a terminal (a log file) the same events are
    plain lines, with a progress line once a minute."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from darlei import api, terminal
    from darlei.evolution.engine import Snapshot
    from darlei.evolution.progress import ProgressLines, best_of
    from darlei.formatting import duration

    console = terminal.console(stderr=True)
    live = console.is_terminal
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                        TextColumn("ETA {task.fields[eta]}"), console=console, disable=not live)
    task = progress.add_task("env steps", total=None, info="", eta="-")
    lines = ProgressLines(progress.console.print, every_s=None if live else 60.0)

    def on_start(config: Any) -> None:
        ev = config.evolution
        console.print(f"[bold]darlei evolve[/] {run_dir}: P={ev.population} "
                      f"T={ev.tournaments_per_generation} generations={ev.generations} "
                      f"workers={len(ev.gpus) * ev.workers_per_gpu if ev.gpus else ev.workers}"
                      f" seed={config.seed} steps/agent={config.train.total_steps:,}")
        if not ev.gpus and config.task.num_envs >= GPU_SIZED_ENVS:
            console.print(f"  note: {config.task.num_envs} envs per creature x "
                          f"{config.train.total_steps:,} steps is sized for GPUs; on CPU workers "
                          "this runs for days (the ETA follows once trainings report). Faster: "
                          "--gpus 0,1 --workers-per-gpu K, or a cluster (docs/cluster.md)")
        progress.start()  # only now: an error before this is one line, with no bar above it

    def on_progress(s: Snapshot) -> None:
        lines(s)  # the events above the bar; in a log file, a progress line a minute too
        rate = f"{s.steps_per_s:,.0f} steps/s" if s.steps_per_s else "- steps/s"
        progress.update(task, total=s.steps_total, completed=s.steps_done, eta=duration(s.eta_s),
                        info=f"agents {s.finished}/{s.total}  gen {s.generation}  running "
                             f"{s.running}  failed {s.failed}  {rate}  {best_of(s)}")

    sampler = Progress(TextColumn("[bold]sampling the initial creatures"), BarColumn(),
                       MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                       transient=True, disable=not live)  # gone once done: no bar above errors
    sampling = sampler.add_task("sampling", total=0)
    said = {"at": 0.0}

    def on_sampling(done: int, total: int) -> None:
        """A new run's initial population: minutes of silence for a large one, otherwise."""
        if live:
            sampler.update(sampling, completed=done, total=total)
            sampler.start()
            if done >= total:
                sampler.stop()
            return
        now = time.monotonic()
        if done == total or now - said["at"] >= 30.0:
            said["at"] = now
            console.print(f"  sampling the initial population: {done:,}/{total:,} candidates "
                          "grown and creatures checked")

    try:
        api.evolve(run_dir, run_config, resume=resume, executor=executor,
                   ray_address=ray_address, execution=execution, progress=False,
                   on_progress=on_progress, on_start=on_start, on_sampling=on_sampling)
    finally:  # on Ctrl-C too: the CLI then says how to finish the run
        sampler.stop()
        progress.stop()


def _print_summary(s: dict[str, Any]) -> None:
    from rich.table import Table

    from darlei import terminal
    from darlei.store.records import hardware_line

    console = terminal.console()
    c = s["counts"]
    state = f"{s['held_by']} running" if s["held_by"] else "no engine running"
    unborn = f", {s['unborn']} children not made yet" if s.get("unborn") else ""
    console.print(f"[bold]{s['run_dir']}[/] (seed {s['seed']}, {state}): "
                  f"{c['done']} done, {c['failed']} failed, {c['running']} running, "
                  f"{c['pending']} pending{unborn} of {s['total']} agents; generation "
                  f"{s['generation']} of {s['generations']}")
    if s["mean_train_s"] is not None:
        per = s["wall_per_agent_per_worker_s"]
        console.print(f"training: {s['mean_train_s']:.1f} s per agent (one agent's training, "
                      "mean)")
        console.print(f"wall clock: {(s['wall_s'] or 0) / 60:.1f} min; "
                      f"{(per or 0) / 60:.2f} min per finished agent per worker (the run's "
                      f"wall clock x {s['workers']} workers / agents finished: trainings and "
                      "everything between them)")
    if s["hardware"]:
        console.print(f"trained on: {hardware_line(s['hardware'])}")
    b = s.get("brain")
    if b:
        shot = (f"; held-out zero-shot {number(b['held_out_zero_shot'])} at "
                f"v{b['probed_version']:05d}" if b["held_out_zero_shot"] is not None else "")
        damaged = f" ({b['damaged']} damaged)" if b["damaged"] else ""
        console.print(f"brain: {b['versions']} versions{damaged}, current v{b['current']:05d} "
                      f"({(b['env_steps'] or 0) / 1e6:.1f}M env steps merged){shot}")
    gens = Table(title="generations (of the aging window: an agent's is the window's when it "
                       "was made, not its number of mutations)")
    for col in ("generation", "agents", "done", "failed", "best fitness"):
        gens.add_column(col, justify="right")
    for g in s["per_generation"]:
        gens.add_row(str(g["generation"]), str(g["agents"]), str(g["done"]), str(g["failed"]),
                     number(g["best_fitness"]))
    console.print(gens)
    if s["best"]:
        best = Table(title="best agents")
        for col in ("id", "fitness", "speed m/s", "return", "window gen", "mutations",
                    "lineage (to the ancestor)"):
            best.add_column(col)
        for b in s["best"]:
            best.add_row(b["id"], number(b["fitness"]), number(b["forward_speed"]),
                         number(b["mean_return"], 1), str(b["generation"]),
                         str(b["mutations"]), " <- ".join(b["lineage"]))
        console.print(best)
    if len(s["nodes"]) > 1 or any(n["node"].startswith("ray:") for n in s["nodes"]):
        nodes = Table(title="nodes" + (f" ({s['slots_now']} slots now)"
                                       if s["slots_now"] is not None else ""))
        for col in ("node", "done", "failed", "mean training s"):
            nodes.add_column(col)
        for n in s["nodes"]:
            nodes.add_row(n["node"], str(n["done"]), str(n["failed"]),
                          number(n["mean_train_s"], 1))
        console.print(nodes)
    elif s["slots_now"] is not None:
        console.print(f"{s['slots_now']} training slots now (trainings the engine's executor "
                      "runs at once)")
    for f in s["failures"][:10]:
        console.print(f"[red]failed[/] {f['id']}: {f['failure']}")
    if len(s["failures"]) > 10:
        console.print(f"... and {len(s['failures']) - 10} more failures (see --json)")

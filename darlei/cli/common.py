"""Pieces shared by the command modules: the config options, building a RunConfig from them,
the parser of comma-separated integer lists, a progress bar for staged work, and the live
display of a batch of trainings."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import typer

from darlei import config as cfg
from darlei.errors import ConfigError

PRESET_HELP = (f"Preset to start from: {', '.join(cfg.PRESETS)} (default: "
               f"{cfg.DEFAULT_PRESET}).")
CONFIG_HELP = "YAML config file (as `darlei config` prints it); applied over the preset."
SET_HELP = "Override one field, e.g. --set ppo.horizon=32 (repeatable)."

MAX_SECONDS = 3600.0
"""The longest video or measurement a command makes (--seconds): an hour."""
MAX_SEEDS = 1000
"""The most seeds per agent (and task) of `noise` and `evaluate`: each is a whole training."""
MAX_WORKERS = 10_000
"""The most concurrent trainings a command starts (--workers)."""
MAX_PIXELS = 16_384
"""The widest or tallest picture or video (--width, --height): MuJoCo's framebuffer limit."""

PresetOption = typer.Option(cfg.DEFAULT_PRESET, "--preset", "-p", help=PRESET_HELP,
                            show_default=False)  # the help names it, as evolve's does
ConfigOption = typer.Option(None, "--config", "-c", help=CONFIG_HELP, exists=False)
SetOption = typer.Option(None, "--set", help=SET_HELP)
BACKEND_HELP = ("Physics backend (task.backend): cpu, warp (MuJoCo Warp, GPU) or auto (warp when "
                "a CUDA GPU and mujoco-warp are present).")
BackendOption = typer.Option(None, "--backend", help=BACKEND_HELP)


def build_config(preset: str | None, config_file: Path | None, sets: list[str] | None,
                 *, base: cfg.RunConfig | None = None, **fields: object) -> cfg.RunConfig:
    """The preset (or `base`), then the YAML file's fields, then --set overrides, then options
    (`darlei.config.build`, what `darlei.config(...)` gives a script)."""
    return cfg.build(preset, config_file, sets or (), base=base, **fields)


def check_sizes(config: cfg.RunConfig, workers: int = 1) -> None:
    """Refuse, before anything is allocated or written, a training too big for this machine's
    memory or past any sane size (darlei/rl/footprint.py), with the estimate in the message."""
    from darlei.rl.footprint import check_training

    check_training(config.ppo, config.task.num_envs, workers=workers)


def parse_ints(text: str, option: str, *, low: int | None = None, distinct: bool = False,
               non_empty: bool = True) -> tuple[int, ...]:
    """'256,1024,4096' -> (256, 1024, 4096); a ConfigError naming `option` on anything else.

    Blanks around commas are ignored; `low` is the least value allowed, `distinct` refuses a
    repeated value, `non_empty` an empty list.
    """
    parts = [p.strip() for p in text.split(",")]
    parts = [p for p in parts if p]
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        raise ConfigError(f"{option} must be comma-separated integers, got {text!r}") from None
    if non_empty and not values:
        raise ConfigError(f"{option} needs at least one value, got {text!r}")
    if low is not None and any(v < low for v in values):
        raise ConfigError(f"{option} values must be >= {low}, got {text!r}")
    if distinct and len(set(values)) != len(values):
        raise ConfigError(f"{option} values must be distinct, got {text!r}")
    return values


class Interrupted(Exception):  # noqa: N818 - a Ctrl-C, not an error
    """Ctrl-C that a command handled; its message says what was kept (exit status 130)."""


@contextlib.contextmanager
def stage_bar(description: str) -> Iterator[Callable[[str, int, int], None]]:
    """A transient rich bar driven by progress(stage, done, total) callbacks (report, sweeps)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from darlei import terminal

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  transient=True, console=terminal.console(stderr=True)) as bar:
        task = bar.add_task(description, total=None)

        def update(stage: str, done: int, total: int) -> None:
            bar.update(task, description=f"{description}: {stage}", completed=done, total=total)

        yield update


@contextlib.contextmanager
def batch_display(quiet: bool, name: str
                  ) -> Iterator[tuple[Callable[[str], None], Callable[[Any], None]]]:
    """say(line) and on_progress(batch.Progress) for `darlei noise` and `darlei evaluate`: a
    bar of env steps with an ETA on a terminal, each finished training printed above it;
    without a terminal plain lines, and a progress line with the ETA as soon as the speed is
    measured, then once a minute; nothing with --json."""
    if quiet:
        yield (lambda line: None), (lambda p: None)
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from darlei import terminal
    from darlei.formatting import duration

    console = terminal.console(stderr=True)
    live = console.is_terminal
    bar = Progress(TextColumn("[bold]env steps"), BarColumn(), TextColumn("{task.fields[info]}"),
                   TimeElapsedColumn(), TextColumn("ETA {task.fields[eta]}"), console=console,
                   disable=not live)
    task = bar.add_task(name, total=None, info="", eta="-")
    last = {"line": 0.0}

    def say(line: str) -> None:
        bar.console.print(f"  {line}", highlight=False)

    def on_progress(p: Any) -> None:
        rate = f"{p.steps_per_s:,.0f} steps/s" if p.steps_per_s else "- steps/s"
        info = f"trainings {p.done}/{p.total}  running {p.running}  {rate}"
        bar.update(task, total=p.steps_total, completed=p.steps_done, info=info,
                   eta=duration(p.eta_s))
        first = not last["line"] and p.steps_per_s is not None  # as soon as it is measured
        if not live and (first or p.elapsed_s - last["line"] >= 60.0):
            last["line"] = max(p.elapsed_s, 1e-9)
            console.print(f"  progress: {p.steps_done:,} of {p.steps_total:,} env steps, "
                          f"{info}, ETA {duration(p.eta_s)}", highlight=False)

    bar.start()
    try:
        yield say, on_progress
    finally:  # on Ctrl-C too: the CLI then says what was kept
        bar.stop()

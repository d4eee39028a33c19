"""`darlei sweep envs|radius`: the paper's training sweeps (experiments in darlei/bench)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from darlei import config as cfg
from darlei.cli.common import (
    ConfigOption,
    PresetOption,
    SetOption,
    build_config,
    check_sizes,
    parse_ints,
    stage_bar,
)
from darlei.cli.help import Typer
from darlei.cli.paths import Output, check_outputs
from darlei.errors import ConfigError

sweep_app = Typer(help="Train the same creatures across settings (the paper's figures 3, 4).",
                  no_args_is_help=True)


def _sweep(kind: str, settings: list, out: Path, preset: str, config: Path | None,
           sets: list[str] | None, steps: int | None, creatures: int,
           models: list[Path] | None) -> None:
    """Train the creatures at every setting, draw the figure, print one line per training."""
    from darlei.bench import sweep

    base = sweep.replace_steps(build_config(preset, config, sets), steps)
    check_outputs(Output(out, "dir", "--out"))
    for s in settings:
        config = base
        for path, value in s.sets.items():
            config = cfg.set_path(config, path, value)
        check_sizes(config)
    bodies = sweep.sweep_creatures(base, creatures, models or [])
    with stage_bar(f"sweep {kind}") as update:
        rows = sweep.run_sweep(kind, settings, bodies, base, out, progress=update)
    paths = sweep.sweep_figure(rows, kind, out)
    for r in rows:
        fit = "failed: " + r["failure"] if r.get("failure") else f"fitness {r['fitness']:.2f}"
        wall = f"{r['train_wall_s']:.1f} s" if r.get("train_wall_s") is not None else ""
        typer.echo(f"{r['setting']:>18} {r['creature']:>8}  {fit}  {wall}")
    typer.echo(f"results: {out / 'results.jsonl'}; figure: {paths[0]}")


StepsOption = typer.Option(None, "--steps", help="Env steps per training (train.total_steps).")
CreaturesOption = typer.Option(3, "--creatures", min=0, max=10_000,
                               help="Creatures sampled from the seed (ignored with --model).")
ModelsOption = typer.Option(None, "--model", help="Creature file (repeatable).")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.add_typer(sweep_app, name="sweep")

    @sweep_app.command("envs")
    def sweep_envs(
        out: Annotated[Path, typer.Option("--out", help="Results folder.")] = Path("sweep-envs"),
        envs: Annotated[str | None, typer.Option(
            "--envs", help="Comma-separated env counts (default: by preset).")] = None,
        horizons: Annotated[str | None, typer.Option(
            "--horizons", help="Comma-separated horizons, one per env count.")] = None,
        steps: int | None = StepsOption,
        creatures: int = CreaturesOption,
        model: list[Path] | None = ModelsOption,
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
    ) -> None:
        """Env count against horizon at constant experience per update (paper: 2048x64 ..
        16384x8; demo and smoke presets: 64 .. 512 envs)."""
        from darlei.bench import sweep

        pairs = list(sweep.ENV_SWEEPS.get(preset, sweep.ENV_SWEEPS["paper"]))
        if envs is not None or horizons is not None:
            if envs is None or horizons is None:
                raise ConfigError("give --envs and --horizons together")
            ns, hs = parse_ints(envs, "--envs", low=1), parse_ints(horizons, "--horizons", low=1)
            if len(ns) != len(hs):
                raise ConfigError("--envs and --horizons need the same number of values")
            pairs = list(zip(ns, hs, strict=True))
        _sweep("envs", sweep.env_settings(pairs), out, preset, config, set_, steps, creatures,
               model)

    @sweep_app.command("radius")
    def sweep_radius(
        out: Annotated[Path, typer.Option("--out", help="Results folder.")] = Path("sweep-radius"),
        radii: Annotated[str, typer.Option(
            "--radii", help="Comma-separated env radii (m).")] = "1,2,5",
        steps: int | None = StepsOption,
        creatures: int = CreaturesOption,
        model: list[Path] | None = ModelsOption,
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
    ) -> None:
        """Env radius with inter-agent collisions on (paper's figure 4: 1, 2, 5 m)."""
        from darlei.bench import sweep

        try:
            values = [float(v) for v in radii.split(",") if v.strip()]
        except ValueError:
            raise ConfigError(f"--radii: expected numbers, got {radii!r}") from None
        _sweep("radius", sweep.radius_settings(values), out, preset, config, set_, steps,
               creatures, model)

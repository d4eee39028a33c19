"""`darlei config`: show the full configuration a preset, file and overrides give, or (`--list`)
every registered world, selection strategy, fitness measure and executor with where it came
from."""

from __future__ import annotations

from pathlib import Path

import typer

from darlei import config as cfg
from darlei.cli.common import ConfigOption, PresetOption, SetOption, build_config


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("config")
    def config_show(
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
        list_: bool = typer.Option(False, "--list", metavar="",
                                   help="List the registered extensions instead."),
    ) -> None:
        """Print the full YAML config of a preset (with a file and overrides applied)."""
        if list_:
            typer.echo(registered())
            return
        typer.echo(cfg.dump_yaml(build_config(preset, config, set_)), nl=False)


def registered() -> str:
    """Each registry's entries, one line each: name, source, knobs, summary; then the plugins
    that failed to load."""
    from darlei.registry import REGISTRIES

    lines = []
    for registry in REGISTRIES:
        entries = list(registry)
        lines.append(f"{registry.plural} ({registry.key}; plugins: entry points "
                     f"{registry.group}):")
        width = max(len(e.name) for e in entries)
        for e in entries:
            knobs = f" [{e.config.__name__}]" if e.config is not None else ""
            source = "" if e.source == "darlei" else f" (from {e.source})"
            lines.append(f"  {e.name:<{width}}  {e.summary}{knobs}{source}")
        for label, why in registry.broken.items():
            lines.append(f"  ! {label}: failed to load: {why}")
    return "\n".join(lines)

"""`darlei config`: show the full configuration a preset, file and overrides give."""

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
    ) -> None:
        """Print the full YAML config of a preset (with a file and overrides applied)."""
        typer.echo(cfg.dump_yaml(build_config(preset, config, set_)), nl=False)

"""Pieces shared by the command modules: building a RunConfig from preset, file and overrides."""

from __future__ import annotations

from pathlib import Path

import typer

from darlei import config as cfg

PRESET_HELP = f"Preset to start from: {', '.join(cfg.PRESETS)}."
CONFIG_HELP = "YAML config file (as `darlei config` prints it); applied over the preset."
SET_HELP = "Override one field, e.g. --set ppo.horizon=32 (repeatable)."

PresetOption = typer.Option("demo", "--preset", "-p", help=PRESET_HELP)
ConfigOption = typer.Option(None, "--config", "-c", help=CONFIG_HELP, exists=False)
SetOption = typer.Option(None, "--set", help=SET_HELP)
BACKEND_HELP = ("Physics backend (task.backend): cpu, warp (MuJoCo Warp, GPU) or auto (warp when "
                "a CUDA GPU and mujoco-warp are present).")
BackendOption = typer.Option(None, "--backend", help=BACKEND_HELP)


def build_config(preset: str, config_file: Path | None, sets: list[str] | None,
                 **fields: object) -> cfg.RunConfig:
    """The preset, then the YAML file's fields, then --set overrides, then explicit options.

    `fields` maps dotted config paths to values of dedicated CLI options; None means "not given".
    """
    config = cfg.preset(preset)
    if config_file is not None:
        config = cfg.merge(config, cfg.load_yaml_dict(config_file))
    config = cfg.override(config, sets or [])
    for path, value in fields.items():
        if value is not None:
            config = cfg.set_path(config, path.replace("__", "."), value)
    return config

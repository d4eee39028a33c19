"""Every `darlei ... --help` reads cleanly (no `<bool>` on flags, arguments as MODEL, each default
said once), and `darlei --version`."""

from __future__ import annotations

import re
from importlib import metadata

import pytest
from typer.main import get_command

import darlei
from darlei.cli import app, main


def command_paths(group=None, prefix=()) -> list[tuple[str, ...]]:
    """Every command and group of the CLI, as argv prefixes."""
    group = group or get_command(app)
    paths = [prefix]
    for name, cmd in getattr(group, "commands", {}).items():
        paths += command_paths(cmd, (*prefix, name))
    return paths


def help_of(capsys, path) -> str:
    assert main([*path, "--help"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("path", command_paths(), ids=lambda p: " ".join(p) or "darlei")
def test_help_reads_cleanly(capsys, path) -> None:
    text = help_of(capsys, path)
    assert "Usage: darlei" in text and "--help" in text
    assert "<bool>" not in text
    usage = next(line for line in text.splitlines() if "Usage:" in line)
    assert not re.search(r"[{}]", usage), usage  # MODEL, not {model}
    preset = re.search(r"--preset (.*?) --[a-z]", " ".join(text.split()))
    if preset is not None:  # its help up to the next option
        assert preset.group(1).count("default") == 1, preset.group(1)


def test_an_argument_is_written_in_capitals_in_the_usage_line(capsys) -> None:
    text = help_of(capsys, ("render",))
    assert "Usage: darlei render [OPTIONS] MODEL" in " ".join(text.split())
    text = help_of(capsys, ("status",))
    assert "darlei status [OPTIONS] RUN_DIR" in " ".join(text.split())


def test_version(capsys) -> None:
    assert main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    assert re.fullmatch(r"darlei \S+ \(mujoco \S+, torch \S+, python \S+\)", out), out
    assert out.split()[1] == darlei.__version__ == metadata.version("darlei")

"""How `darlei ... --help` shows itself (typer's own rendering, less two of its habits), and
`darlei --version`.

Typer (0.2x) labels every flag with a type, so a flag reads `--force <bool>` and the help
option `--help <bool>`, and writes a required argument in the usage line as `{model}`.
darlei's commands and groups are built from the classes here (`Typer` below gives them to every
command), which show flags bare and arguments as `MODEL` (`[MODEL]` when optional), as click
does.
"""

from __future__ import annotations

import platform
from typing import Annotated, Any

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup


def _bare(option: Any) -> Any:
    """A flag without a type label (its metavar, unless it has one)."""
    if option is not None and getattr(option, "is_flag", False) and option.metavar is None:
        option.metavar = ""
    return option


def _usage_name(argument: TyperArgument) -> str:
    name = argument.metavar or (argument.name or "").upper()
    if argument.nargs != 1:
        name += "..."
    return name if argument.required else f"[{name}]"


class _BareFlags:
    """Flags (and the help option) shown without a type label."""

    params: list[Any]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            _bare(param)

    def get_help_option(self, ctx: Any) -> Any:
        return _bare(super().get_help_option(ctx))  # type: ignore[misc]


class Command(_BareFlags, TyperCommand):
    """A darlei command (module docstring)."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument):
                pieces.append(_usage_name(param))
            else:
                pieces.extend(param.get_usage_pieces(ctx))
        return pieces


class Group(_BareFlags, TyperGroup):
    """A darlei command group (module docstring)."""


class Typer(typer.Typer):
    """typer.Typer whose groups are `Group` and whose commands are `Command`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(cls=Group, **kwargs)

    def command(self, *args: Any, cls: type[TyperCommand] | None = None, **kwargs: Any) -> Any:
        return super().command(*args, cls=cls or Command, **kwargs)


def version_line() -> str:
    """darlei's version, with the versions of what decides its numbers (read from the installed
    packages' metadata: nothing is imported)."""
    from importlib import metadata

    from darlei import __version__

    def of(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"

    return (f"darlei {__version__} (mujoco {of('mujoco')}, torch {of('torch')}, python "
            f"{platform.python_version()})")


def _show_version(value: bool) -> None:
    if value:
        typer.echo(version_line())
        raise typer.Exit()


def add_version(app: typer.Typer) -> None:
    """Give `app` the option `--version`: print `version_line()` and exit 0."""
    @app.callback()
    def root(version: Annotated[bool, typer.Option(
            "--version", help="Print darlei's version and exit.", callback=_show_version,
            is_eager=True)] = False) -> None:
        pass

"""`darlei compare`: several runs side by side on one page."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from darlei.cli.paths import Output, check_outputs
from darlei.errors import RunError


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("compare")
    def compare(
        run_dirs: Annotated[list[Path], typer.Argument(
            metavar="RUN_DIR", help="Run directories (each holds population.sqlite).")],
        out: Annotated[Path, typer.Option(
            "--out", help="Folder to write index.html and figures/ into.")],
    ) -> None:
        """Write OUT/index.html: per run and generation, fitness, diversity and compute spent."""
        from darlei.analysis.compare_report import build_comparison
        from darlei.analysis.rundata import read_run

        for path in run_dirs:
            if not (path.is_dir() and (path / "population.sqlite").is_file()):
                raise RunError(f"{path} is not a run directory (no population.sqlite)")
        check_outputs(Output(out, "dir", "--out"))
        index = build_comparison([read_run(p) for p in run_dirs], out)
        if len(run_dirs) == 1:
            typer.echo("note: one run given: compare sets two or more side by side "
                       "(`darlei report RUN_DIR` shows one run in full)", err=True)
        typer.echo(f"comparison: {index}")

"""`darlei recover`: rebuild a damaged population store from the rows that still read."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from darlei.cli.paths import check_run_dir


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("recover")
    def recover_cmd(
        run_dir: Annotated[Path, typer.Argument(help="Run directory whose store is damaged.")],
        force: Annotated[bool, typer.Option(
            "--force", help="Rebuild even a store that passes SQLite's integrity check.")] = False,
    ) -> None:
        """Copy every readable agent of a damaged store into a new one (the old file is kept).

        Agents whose rows cannot be read but whose index entries can are kept, so `darlei
        evolve --resume` neither loses nor reuses them: done, with its figures, where their
        result.json reads; failed otherwise.
        """
        from darlei.store.recover import recover

        check_run_dir(run_dir)
        done = recover(run_dir, force=force)
        typer.echo(done.summary())
        typer.echo(f"resume the run with `darlei evolve --resume --run-dir {run_dir}`")

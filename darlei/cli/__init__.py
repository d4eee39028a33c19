"""The `darlei` command line: one typer app, with each area's commands in its own module.

Every `DarleiError` raised below a command becomes a one-line message on stderr and exit
status 2; Ctrl-C exits with 130. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import importlib
import os
import sys

# Before torch is imported anywhere: idle OpenMP workers that spin stall the simulator threads
# and other processes by 10-30x on a small CPU (calibration.md); passive waiting bounds it.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import typer

from darlei.errors import DarleiError

app = typer.Typer(
    name="darlei",
    help="Evolve UNIMAL creatures: each body learns to walk by PPO in parallel MuJoCo simulations.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(help="Measure throughput against the physical ceiling and a peer.",
                        no_args_is_help=True)
app.add_typer(bench_app, name="bench")

# Each module defines register(app, bench_app); listed in the order of `darlei --help`.
COMMAND_MODULES = [
    "darlei.cli.morphology",
    "darlei.cli.config_cmd",
    "darlei.cli.sim",
    "darlei.cli.train",
    "darlei.cli.evolve",
    "darlei.cli.analysis",
]

for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app, bench_app)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `darlei` script; returns the exit status."""
    try:
        app(args=argv)
    except DarleiError as e:
        print(f"darlei: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("darlei: interrupted", file=sys.stderr)
        return 130
    except SystemExit as e:  # click ends every command this way, usage errors included
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`darlei bench sim`: batched-task throughput against the MuJoCo ceiling and a gymnasium peer."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from darlei import terminal
from darlei.cli.common import (
    MAX_SECONDS,
    ConfigOption,
    PresetOption,
    SetOption,
    build_config,
    parse_ints,
)
from darlei.cli.paths import Output, check_outputs
from darlei.errors import ConfigError

ModelArg = typer.Argument(None, help="Genome JSON or MJCF file (default: the packaged quadruped).")
EnvsOption = typer.Option("256,1024,4096", "--envs", help="Env counts to measure.")
SecondsOption = typer.Option(5.0, "--seconds", min=0.01, max=MAX_SECONDS,
                             help="Seconds per measurement.")
PeerEnvsOption = typer.Option(16, "--peer-envs", min=1, max=4096,
                              help="Envs of the SyncVectorEnv peer.")
RepeatsOption = typer.Option(1, "--repeats", max=1000, help="Measure every N this many times, "
                             "interleaved; rows are the median runs.")
JsonOption = typer.Option(False, "--json", metavar="", help="Print the result as JSON.")
OutOption = typer.Option(None, "--out", "-o", help="Also write the JSON here.")


def parse_counts(text: str) -> list[int]:
    """'256,1024,4096' -> [256, 1024, 4096]; ConfigError on anything else."""
    from darlei.rl.footprint import LIMITS

    counts = list(parse_ints(text, "--envs", low=1))
    if max(counts) > LIMITS["task.num_envs"]:
        raise ConfigError(f"--envs values must be <= {LIMITS['task.num_envs']:,}, got "
                          f"{max(counts):,}")
    return counts


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @bench_app.command("sim")
    def bench_sim_cmd(
        model: Path | None = ModelArg,
        envs: str = EnvsOption,
        seconds: float = SecondsOption,
        peer_envs: int = PeerEnvsOption,
        repeats: int = RepeatsOption,
        json_out: bool = JsonOption,
        out: Path | None = OutOption,
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
    ) -> None:
        """Env steps/s of the full task for each N, the physics ceiling and the gymnasium peer."""
        from darlei.bench.sim import bench_sim, format_table
        from darlei.tasks.body import quadruped_xml

        run = build_config(preset, config, set_)
        check_outputs(out and Output(out, "file", "--out"))
        if repeats < 1:
            raise ConfigError(f"--repeats must be >= 1, got {repeats}")
        if model is None:
            name, xml = "quadruped", quadruped_xml()
        else:
            from darlei.morphology.model_file import load_model_file

            name, xml = load_model_file(model, run.morphology)
        try:
            import gymnasium  # noqa: F401
        except ImportError:
            raise ConfigError("bench sim needs gymnasium: pip install 'darlei[bench]'") from None
        console = terminal.console(stderr=True)
        with console.status("measuring") as status:
            result = bench_sim(xml, run.task, parse_counts(envs), seconds=seconds,
                               peer_envs=peer_envs, seed=run.seed, repeats=repeats,
                               progress=lambda msg: status.update(f"measuring {msg}"))
        result["model"] = name
        text = json.dumps(result, indent=2)
        if out is not None:
            out.write_text(text + "\n")
        if json_out:
            typer.echo(text)
            return
        rows = format_table(result)
        table = Table(title=f"bench sim: {name}, {result['machine']['cores']} cores, "
                            f"substeps {result['substeps']}")
        for h in rows[0]:
            table.add_column(h, justify="right")
        for r in rows[1:]:
            table.add_row(*r)
        terminal.console().print(table)

"""`darlei sample` and `darlei mutate`: random UNIMAL creatures and their mutants as files."""

from __future__ import annotations

import errno
import time
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from darlei import terminal
from darlei.cli.common import ConfigOption, PresetOption, SetOption, build_config
from darlei.cli.paths import Output, check_outputs
from darlei.errors import DarleiError, GenomeError
from darlei.io import write_text
from darlei.morphology.genome import Genome

MAX_COUNT = 100_000
"""The most creatures one `sample` writes (each is two files, and candidates are 10x more)."""
CountOption = typer.Option(10, "--count", "-n", min=1, max=MAX_COUNT, help="Creatures to write.")
SeedOption = typer.Option(None, "--seed", "-s", min=0,
                          help="Root seed (default: the config's seed).")
SampleOutOption = typer.Option(Path("creatures"), "--out", "-o",
                               help="Directory for <id>.json and <id>.xml.")
PrefixOption = typer.Option("g", "--prefix", help="Id prefix of the creatures.")
GenomeArgument = typer.Argument(..., help="Parent genome JSON file.")
MutateOutOption = typer.Option(Path("creatures"), "--out", "-o",
                               help="Directory for the child's <id>.json and <id>.xml.")
ChildIdOption = typer.Option(None, "--id", help="Child id (default: <parent>-m<seed>).")


def summary(genome: Genome) -> str:
    """One line per creature: limbs, joints (= motors), feet."""
    return (f"{genome.id}: {genome.num_limbs} limbs, {genome.num_joints} joints, "
            f"{len(genome.leaves())} feet")


def read_genome(path: Path) -> Genome:
    """A genome file, with a one-line GenomeError for anything unreadable or malformed."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise GenomeError(f"cannot read genome file {path}: {e}") from None
    try:
        return Genome.from_json(text)
    except GenomeError as e:
        raise GenomeError(f"{path}: {e}") from None


def write_creature(genome: Genome, xml: str, out: Path) -> None:
    """Write <id>.json and <id>.xml into `out`; a full disk propagates as OSError, so the CLI
    says to free space (exit status 75), anything else unwritable is a one-line DarleiError."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / f"{genome.id}.json", genome.to_json())
        write_text(out / f"{genome.id}.xml", xml)
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise
        raise DarleiError(f"cannot write to {out}: {e}") from None


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("sample")
    def sample(
        count: int = CountOption,
        seed: int | None = SeedOption,
        out: Path = SampleOutOption,
        prefix: str = PrefixOption,
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
    ) -> None:
        """Sample COUNT unique valid UNIMAL creatures (as the initial population is drawn)."""
        from darlei import api
        from darlei.morphology.genome import check_id
        from darlei.morphology.mjcf import to_xml
        from darlei.morphology.sample import candidate_id
        from darlei.morphology.validate import check_config

        run = build_config(preset, config, set_, seed=seed)
        check_outputs(Output(out, "dir", "--out"))
        cfg = run.morphology
        check_config(cfg)  # before the progress bar, so a refusal is the only line printed
        check_id(candidate_id(prefix, 0), "--prefix: the id")
        console = terminal.console(stderr=True)
        start = time.perf_counter()
        with Progress(TextColumn("[bold]sampling"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=console, transient=True) as bar:
            task = bar.add_task("candidates", total=count * max(cfg.candidate_factor, 1))
            pool = api.sample(count, config=run, prefix=prefix,
                              progress=lambda done, total: bar.update(task, completed=done,
                                                                      total=total))
        for genome in pool:
            write_creature(genome, to_xml(genome, cfg), out)
            typer.echo(summary(genome))
        typer.echo(f"wrote {len(pool)} creatures to {out} (seed {run.seed}, "
                   f"{time.perf_counter() - start:.1f} s)")

    @app.command("mutate")
    def mutate_cmd(
        genome_file: Path = GenomeArgument,
        seed: int | None = SeedOption,
        out: Path = MutateOutOption,
        child_id: str | None = ChildIdOption,
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
    ) -> None:
        """Apply one random mutation operator to a genome and write the child."""
        from darlei import api
        from darlei.morphology.mjcf import to_xml

        run = build_config(preset, config, set_, seed=seed)
        check_outputs(Output(out, "dir", "--out"))
        parent = read_genome(genome_file)
        try:
            child = api.mutate(parent, seed=run.seed, config=run, child_id=child_id)
        except GenomeError as e:
            raise GenomeError(f"{genome_file}: {e}") from None
        write_creature(child, to_xml(child, run.morphology), out)
        typer.echo(f"{child.mutation}: {parent.id} ({parent.num_limbs} limbs) -> {summary(child)}")
        typer.echo(f"wrote {out / (child.id + '.json')} and {out / (child.id + '.xml')}")

"""`darlei report` and `darlei render`: looking at runs and creatures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from darlei.cli.common import (
    MAX_PIXELS,
    MAX_SECONDS,
    ConfigOption,
    PresetOption,
    SetOption,
    build_config,
    stage_bar,
)
from darlei.cli.paths import Output, check_outputs
from darlei.errors import ConfigError, RunError


def _is_run_dir(path: Path) -> bool:
    return path.is_dir() and (path / "population.sqlite").is_file()


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    @app.command("report")
    def report(
        run_dir: Annotated[Path, typer.Argument(help="Run directory (holds population.sqlite).")],
        videos: int = typer.Option(0, "--videos", min=0, max=1000,
                                   help="Film the K best agents walking."),
        best: int = typer.Option(10, "--best", min=1, max=100_000,
                                 help="Rows of the best-agents table."),
        seconds: float = typer.Option(8.0, "--seconds", min=0.5, max=MAX_SECONDS,
                                      help="Length of each video."),
        no_thumbs: bool = typer.Option(False, "--no-thumbnails", metavar="",
                                       help="Skip the creature pictures (faster)."),
        out: Annotated[Path | None, typer.Option(
            "--out", help="Report folder (default: RUN_DIR/report).")] = None,
        compare: Annotated[list[Path] | None, typer.Option(
            "--compare", help="Another run to add to the mutation-cycles figure "
            "(repeatable).")] = None,
    ) -> None:
        """Write RUN_DIR/report/index.html: summary, figures, best agents, family tree."""
        from darlei.analysis.report import Pictures, build_report, default_out
        from darlei.analysis.rundata import read_run

        for path in [run_dir, *(compare or [])]:
            if not _is_run_dir(path):
                raise RunError(f"{path} is not a run directory (no population.sqlite)")
        check_outputs(Output(out if out is not None else run_dir / "report", "dir",
                             "--out" if out is not None else "the report folder"))
        run = read_run(run_dir)
        out_dir = out if out is not None else default_out(run)
        pictures = Pictures()
        with stage_bar("report") as update:
            if not no_thumbs or videos > 0:
                from darlei.render.report_pictures import make_pictures

                pictures = make_pictures(run, out_dir, thumbnails=not no_thumbs, videos=videos,
                                         seconds=seconds, progress=update)
            index = build_report(run, out_dir=out_dir, best_k=best, thumbnails=not no_thumbs,
                                 compare=[read_run(c) for c in compare or []], pictures=pictures)
        if pictures.unavailable:
            typer.echo(f"darlei: pictures left out: {pictures.unavailable}", err=True)
        elif videos == 0:
            typer.echo("no videos (--videos K films the K best agents walking)", err=True)
        typer.echo(f"report: {index}")

    @app.command("render")
    def render_cmd(
        model: Annotated[Path, typer.Argument(
            help="Genome JSON, MJCF file, or a run directory (with --agent).")],
        agent: Annotated[str | None, typer.Option(
            "--agent", help="Agent id, when MODEL is a run directory.")] = None,
        out: Annotated[Path | None, typer.Option("--out", help="PNG file to write.")] = None,
        video: Annotated[Path | None, typer.Option(
            "--video", help="MP4 of the trained agent walking (run directory and --agent).")] = None,
        seconds: float = typer.Option(8.0, "--seconds", min=0.5, max=MAX_SECONDS,
                                      help="Length of the video."),
        width: int = typer.Option(640, "--width", min=16, max=MAX_PIXELS,
                                  help="Image width (pixels)."),
        height: int = typer.Option(480, "--height", min=16, max=MAX_PIXELS,
                                   help="Image height (pixels)."),
        preset: str = PresetOption,
        config: Path | None = ConfigOption,
        set_: list[str] | None = SetOption,
    ) -> None:
        """Draw a creature (PNG), or film a trained agent walking (MP4)."""
        if out is None and video is None:
            raise ConfigError("say what to write: --out FILE.png and/or --video FILE.mp4")
        run_dir = _is_run_dir(model)
        if run_dir and agent is None:
            raise ConfigError(f"{model} is a run directory: name the agent with --agent ID")
        if not run_dir and video is not None:
            raise ConfigError("--video films a trained agent: give a run directory and --agent ID")
        check_outputs(out and Output(out, "file", "--out"),
                      video and Output(video, "file", "--video"))
        from darlei.render import gl

        gl.backend()  # one line naming what was tried, before anything imports mujoco
        from darlei.render import films

        if run_dir:
            from darlei.analysis.rundata import read_run
            from darlei.render.report_pictures import agent_xml

            run = read_run(model)
            record = next((r for r in run.records if r.id == agent), None)
            if record is None:
                raise RunError(f"no agent {agent!r} in {model}")
            xml = agent_xml(run.layout, record, run.config.morphology)
        else:
            from darlei.morphology.model_file import load_model_file

            run_cfg = build_config(preset, config, set_)
            _, xml = load_model_file(model, run_cfg.morphology)
        if out is not None:
            from darlei import api

            api.picture(xml, out, width=width, height=height)
            typer.echo(f"picture: {out}")
        if video is not None:
            films.film_agent(model, agent, video, seconds=seconds, width=width, height=height)
            typer.echo(f"video: {video}")

"""`darlei report`: one folder, RUN_DIR/report/, that opens from disk and shows the whole run.

index.html uses relative paths only (figures/, thumbs/, videos/) and no script, server or CDN,
so the folder can be copied or mailed as it is. A run that crashed or is still running is
reported as it stands: pending and running agents are listed, failed agents get their own table.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from darlei import config as cfg
from darlei.analysis import frames, plots
from darlei.errors import CheckpointError, GenomeError, ModelError, SimulationError
from darlei.store.artifacts import EngineLock, RunLayout
from darlei.store.records import AgentRecord

Progress = Callable[[str, int, int], None]
"""progress(stage, done, total), called as thumbnails and videos are made."""

THUMB_SIZE = (320, 240)


@dataclass(frozen=True)
class RunData:
    """What the report reads from a run directory."""

    layout: RunLayout
    config: cfg.RunConfig
    records: list[AgentRecord]
    created_at: float | None
    engine_running: bool


def read_run(run_dir: Path) -> RunData:
    """The run's config and agents, read through the store without writing to it."""
    from darlei.store.db import Store

    layout = RunLayout(run_dir)
    with Store.open(layout.run_dir, readonly=True) as store:
        return RunData(layout, store.config(), store.agents(), store.created_at(),
                       EngineLock(layout).held())


def agent_xml(layout: RunLayout, record: AgentRecord, morphology: cfg.MorphologyConfig) -> str:
    """The agent's MJCF: the trained model.xml if written, else built from its genome."""
    model = layout.model_file(record.id)
    if model.is_file():
        return model.read_text()
    from darlei.morphology.genome import Genome
    from darlei.morphology.mjcf import to_xml

    return to_xml(Genome.from_json(record.genome_json), morphology)


class ReportBuilder:
    """Writes figures, thumbnails, videos and index.html for one run."""

    def __init__(self, run: RunData, out_dir: Path, progress: Progress | None = None,
                 compare: Sequence[RunData] = ()) -> None:
        self.run = run
        self.compare = list(compare)
        self.out = out_dir
        self.progress = progress or (lambda stage, done, total: None)
        self.thumbs: dict[str, str] = {}
        self.videos: dict[str, str] = {}
        self.thumb_errors: dict[str, str] = {}
        self.video_errors: dict[str, str] = {}

    # -- assets ---------------------------------------------------------------------------------

    def figures(self) -> list[tuple[str, str, str]]:
        """(png, svg, caption) of every figure, paths relative to the report folder."""
        recs = self.run.records
        fig_dir = self.out / "figures"
        rows = frames.generation_stats(recs)
        runs = {_run_name(r, i): r.records for i, r in enumerate([self.run, *self.compare])}
        made = [
            (plots.cycles_figure(runs, fig_dir / "cycles"),
             "Fitness, improvement over the initial ancestor and agents, by mutation cycles"
             + (" (one series per run)." if self.compare else ".")),
            (plots.lineage_figure(recs, fig_dir / "lineages"),
             "Every agent by generation, lines from parent to child, coloured by initial "
             "ancestor; below, the surviving initial ancestors of each generation."),
            (plots.generations_figure(rows, fig_dir / "generations"),
             "Best and median fitness of each generation."),
            (plots.diversity_figure(rows, fig_dir / "diversity"),
             "Morphological diversity of each generation."),
        ]
        return [(self._rel(p[0]), self._rel(p[1]), caption) for p, caption in made]

    def make_thumbnails(self, records: Sequence[AgentRecord]) -> None:
        """A picture of every agent (cached: an existing thumbnail is kept)."""
        from darlei.analysis import render  # imports mujoco: only when pictures are wanted

        thumb_dir = self.out / "thumbs"
        for k, r in enumerate(records):
            path = thumb_dir / f"{r.id}.png"
            if not path.is_file():
                try:
                    xml = agent_xml(self.run.layout, r, self.run.config.morphology)
                    render.write_image(path, render.picture(xml, *THUMB_SIZE))
                except (GenomeError, ModelError) as e:  # this agent only; RenderError stops
                    self.thumb_errors[r.id] = str(e)
                    self.progress("thumbnails", k + 1, len(records))
                    continue
            self.thumbs[r.id] = self._rel(path)
            self.progress("thumbnails", k + 1, len(records))

    def make_videos(self, records: Sequence[AgentRecord], seconds: float) -> None:
        """Films of the given agents walking (those with a checkpoint)."""
        from darlei.analysis import video

        have = [r for r in records if (self.run.layout.agent_dir(r.id) / "checkpoint.pt").is_file()]
        for k, r in enumerate(have):
            path = self.out / "videos" / f"{r.id}.mp4"
            try:
                video.film_agent(self.run.layout.run_dir, r.id, path, seconds=seconds)
            except (CheckpointError, ModelError, SimulationError) as e:  # this agent only
                self.video_errors[r.id] = str(e)
            self.progress("videos", k + 1, len(have))
        self.find_videos()

    def find_videos(self) -> None:
        """Link the videos already in the report folder, and copy in those of the agents' folders."""
        vid_dir = self.out / "videos"
        for r in self.run.records:
            path = vid_dir / f"{r.id}.mp4"
            own = self.run.layout.agent_dir(r.id) / "video.mp4"
            if not path.is_file() and own.is_file():
                vid_dir.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(own, path)
            if path.is_file():
                self.videos[r.id] = self._rel(path)

    def _rel(self, path: Path) -> str:
        return path.relative_to(self.out).as_posix()

    # -- page -----------------------------------------------------------------------------------

    def html(self, figures: list[tuple[str, str, str]], best_k: int) -> str:
        from darlei.analysis.report_html import page

        return page(self, figures, best_k)


def _run_name(run: RunData, i: int) -> str:
    return f"{run.layout.run_dir.name}" if i == 0 else f"{run.layout.run_dir.name} ({i})"


def build_report(run_dir: Path, *, out_dir: Path | None = None, best_k: int = 10,
                 videos: int = 0, video_seconds: float = 8.0, thumbnails: bool = True,
                 compare: Sequence[Path] = (), progress: Progress | None = None) -> Path:
    """Write the report of the run in `run_dir`; the path of its index.html.

    Runs in `compare` are added as more series to the mutation-cycles figure.
    """
    run = read_run(Path(run_dir))
    out = Path(out_dir) if out_dir is not None else run.layout.run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    builder = ReportBuilder(run, out, progress, [read_run(Path(c)) for c in compare])
    figures = builder.figures()
    if thumbnails:
        builder.make_thumbnails(run.records)
    if videos > 0:
        builder.make_videos(frames.best_agents(run.records, videos), video_seconds)
    else:
        builder.find_videos()
    index = out / "index.html"
    tmp = index.with_suffix(".html.tmp")
    tmp.write_text(builder.html(figures, best_k))
    tmp.replace(index)
    return index


def status_line(run: RunData) -> str:
    """'finished', 'running' or 'stopped (crashed or interrupted)' with the agent counts."""
    counts = {s: sum(r.status == s for r in run.records)
              for s in ("done", "failed", "pending", "running")}
    total = run.config.evolution.population + (run.config.evolution.tournaments_per_generation
                                               * run.config.evolution.generations)
    if run.engine_running:
        state = "running"
    elif counts["done"] + counts["failed"] >= total and not (counts["pending"] or counts["running"]):
        state = "finished"
    else:
        state = "stopped before the end (crashed or interrupted; resumable)"
    parts = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    return f"{state}: {len(run.records)} of {total} agents ({parts or 'none yet'}); reported {when}"

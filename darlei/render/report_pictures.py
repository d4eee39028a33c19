"""The report's pictures: a thumbnail of every agent and films of the best, in its folder.

`darlei report` calls `make_pictures` before `darlei.analysis.report.build_report`, which links
what lies in the folder. Without a working OpenGL backend nothing is drawn and the returned
`Pictures` says why and how to get them; the report is written all the same. Thumbnails are
drawn with one GL context for the whole run (a new context per picture costs ~0.2 s of shader
compiling in Mesa's software renderer) and the `THUMBNAIL` look; an existing thumbnail is kept.
This module imports MuJoCo only once a backend is known to work (`import mujoco` raises on a
bad MUJOCO_GL).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from darlei import config as cfg
from darlei.analysis import frames
from darlei.analysis.report import Pictures, thumb_path, video_path
from darlei.analysis.rundata import RunData
from darlei.errors import CheckpointError, GenomeError, ModelError, SimulationError
from darlei.render import RenderError, gl
from darlei.store.artifacts import RunLayout
from darlei.store.records import AgentRecord

Progress = Callable[[str, int, int], None]
"""progress(stage, done, total), called as thumbnails and videos are made."""

THUMB_SIZE = (320, 240)
"""Width and height of a thumbnail in pixels (the page shows them at 120 x 90)."""


def agent_xml(layout: RunLayout, record: AgentRecord, morphology: cfg.MorphologyConfig) -> str:
    """The agent's MJCF: the trained model.xml if written, else built from its genome."""
    model = layout.model_file(record.id)
    if model.is_file():
        return model.read_text()
    from darlei.morphology.genome import Genome
    from darlei.morphology.mjcf import to_xml

    return to_xml(Genome.from_json(record.genome_json), morphology)


def draw_thumbnails(run: RunData, records: Sequence[AgentRecord], out_dir: Path,
                    progress: Progress | None = None) -> dict[str, str]:
    """A thumbnail of each agent not drawn yet; agent id -> why it has none (bad genome)."""
    from darlei.render.offscreen import Offscreen
    from darlei.render.pictures import THUMBNAIL, picture, write_image

    errors: dict[str, str] = {}
    todo = [r for r in records if not thumb_path(out_dir, r.id).is_file()]
    if not todo:
        return errors
    width, height = THUMB_SIZE
    with Offscreen(width, height) as target:
        for k, r in enumerate(todo):
            try:
                xml = agent_xml(run.layout, r, run.config.morphology)
                image = picture(xml, width, height, THUMBNAIL, target)
            except (GenomeError, ModelError) as e:  # this agent only; RenderError stops
                errors[r.id] = str(e)
            else:
                write_image(thumb_path(out_dir, r.id), image, png_level=1)
            if progress:
                progress("thumbnails", k + 1, len(todo))
    return errors


def film_best(run: RunData, out_dir: Path, count: int, seconds: float,
              progress: Progress | None = None) -> dict[str, str]:
    """Films of the `count` best agents that have a checkpoint; agent id -> why one failed."""
    from darlei.render.films import film_agent

    best = frames.best_agents(run.records, count)
    have = [r for r in best if (run.layout.agent_dir(r.id) / "checkpoint.pt").is_file()]
    errors: dict[str, str] = {}
    for k, r in enumerate(have):
        try:
            film_agent(run.layout.run_dir, r.id, video_path(out_dir, r.id), seconds=seconds)
        except (CheckpointError, ModelError, SimulationError) as e:  # this agent only
            errors[r.id] = str(e)
        if progress:
            progress("videos", k + 1, len(have))
    return errors


def make_pictures(run: RunData, out_dir: Path, *, thumbnails: bool = True, videos: int = 0,
                  seconds: float = 8.0, progress: Progress | None = None) -> Pictures:
    """Thumbnails of every agent and films of the `videos` best, written into `out_dir`."""
    if not thumbnails and videos <= 0:
        return Pictures()
    thumb_errors: dict[str, str] = {}
    video_errors: dict[str, str] = {}
    try:
        gl.backend()
        if thumbnails:
            thumb_errors = draw_thumbnails(run, run.records, Path(out_dir), progress)
        if videos > 0:
            video_errors = film_best(run, Path(out_dir), videos, seconds, progress)
    except RenderError as e:
        return Pictures(thumb_errors, video_errors, unavailable=str(e))
    return Pictures(thumb_errors, video_errors)

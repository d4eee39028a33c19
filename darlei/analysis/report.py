"""`darlei report`: one folder, RUN_DIR/report/, that opens from disk and shows the whole run.

index.html uses relative paths only (figures/, thumbs/, videos/) and no script, server or CDN,
so the folder can be copied or mailed as it is. A run that crashed or is still running is
reported as it stands: pending and running agents are listed, failed agents get their own table.

This module writes the figures and the page from the store alone. The pictures are made before
by the render part (`darlei.render.report_pictures`), which writes `thumbs/<id>.png` and
`videos/<id>.mp4` into the report folder and says in a `Pictures` value what it could not
make; the page links whatever pictures are there, so a report without OpenGL is complete but
for them.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from darlei.analysis import evaluation, frames, mutations, nulls, plots
from darlei.analysis.report_html import Figure, PageData, page
from darlei.analysis.rundata import RunData
from darlei.io import write_text


@dataclass(frozen=True)
class Pictures:
    """What the render part reports about the pictures it was asked to make."""

    thumb_errors: Mapping[str, str] = field(default_factory=dict)
    """Agent id -> why it has no thumbnail (its genome or MJCF is unusable)."""
    video_errors: Mapping[str, str] = field(default_factory=dict)
    """Agent id -> why its film failed."""
    unavailable: str | None = None
    """Why no picture could be made at all (no OpenGL), with how to get them; None if made."""


def default_out(run: RunData) -> Path:
    """The report folder of a run unless told otherwise: RUN_DIR/report."""
    return run.layout.run_dir / "report"


def thumb_path(out_dir: Path, agent_id: str) -> Path:
    """Where the thumbnail of an agent lies in a report folder."""
    return Path(out_dir) / "thumbs" / f"{agent_id}.png"


def video_path(out_dir: Path, agent_id: str) -> Path:
    """Where the film of an agent lies in a report folder."""
    return Path(out_dir) / "videos" / f"{agent_id}.mp4"


def _run_name(run: RunData, i: int) -> str:
    return f"{run.layout.run_dir.name}" if i == 0 else f"{run.layout.run_dir.name} ({i})"


@dataclass(frozen=True)
class Nulls:
    """What the run's figures are set against, computed once for the figures and the page."""

    ancestors: list[nulls.AncestorBand]
    """Surviving initial ancestors with random parents, per generation (empty: no parents)."""
    mutations: mutations.MutationAnalysis
    """Mutation effects against the parents' run and retrained fitness, with neutral bands."""


def null_models(run: RunData) -> Nulls:
    """The null models of a run, from its records, retrainings and seed."""
    return Nulls(nulls.random_parent_ancestors(
        run.records, run.config.evolution.tournaments_per_generation, run.config.seed),
        mutations.analyse(run.records, run.retrains, run.config))


def write_figures(run: RunData, out_dir: Path, compare: Sequence[RunData] = (),
                  null: Nulls | None = None) -> list[Figure]:
    """Every figure as PNG and SVG under out_dir/figures/; runs in `compare` add series."""
    recs = run.records
    null = null or null_models(run)
    fig_dir = Path(out_dir) / "figures"
    rows = frames.generation_stats(recs)
    runs = {_run_name(r, i): r.records for i, r in enumerate([run, *compare])}
    fresh = [name for name, r in runs.items() if not nulls.has_parents(r)]
    band = (" The grey band: the same schedule with parents drawn uniformly from each child's "
            f"aging window (95 % of {nulls.NULL_RUNS} simulated runs)." if null.ancestors else "")
    made = [
        (plots.cycles_figure(runs, fig_dir / "cycles"),
         "Fitness, improvement over the initial ancestor and agents, by mutation cycles"
         + (" (one series per run)." if compare else ".")
         + (f" {', '.join(fresh)} (no parents: every agent at 0 cycles) is drawn as the "
            "reference instead: its mean fitness (dashed) and the expected best of as many "
            "random bodies as the evolved run has at each cycle count (dotted)."
            if fresh and len(fresh) < len(runs) else "")),
        (plots.lineage_figure(recs, fig_dir / "lineages", null.ancestors),
         "Every agent by generation, lines from parent to child, coloured by initial "
         "ancestor; below, the surviving initial ancestors of each generation." + band),
        (plots.generations_figure(rows, fig_dir / "generations"),
         "Best and median fitness of each generation."),
        (plots.diversity_figure(rows, fig_dir / "diversity", null.ancestors),
         "Morphological diversity of each generation." + band),
    ]
    if run.brain_versions:
        from darlei.analysis import brain
        from darlei.analysis.brain_plots import brain_figure

        made.append((brain_figure(brain.probe_curve(run.brain_versions, run.brain_probes),
                                  brain.start_rows(recs), fig_dir / "brain"),
                     "The population brain: its zero-shot fitness on the held-out bodies as "
                     "trainings flow into it; each agent's zero-shot fitness and its fitness "
                     "after fine-tuning."))
    m = null.mutations
    if m.run_deltas:
        made.append((plots.mutation_effects_figure(m, fig_dir / "mutation_effects"),
                     "Child minus parent fitness of every child, by mutation operator"
                     + (": against the parent's fitness in the run (left) and against the mean "
                        f"of its retrainings ({m.retrained_parents} parents retrained, right)"
                        if m.retrained_deltas else "")
                     + (". Grey: where an operator's mean falls if every mutation is neutral "
                        f"and only the run's training luck acts (sd {m.noise.sd:.3f}, from "
                        f"{m.noise.bodies} retrained bodies; the left band simulates the "
                        "tournaments that chose the parents)." if m.noise is not None else
                        ". No band: no agent was retrained twice, so the run's training noise "
                        "is not measured (darlei noise).")))
    return [Figure(_rel(png, out_dir), _rel(svg, out_dir), caption)
            for (png, svg), caption in made]


def write_evaluation_figures(run: RunData, rows: Sequence[evaluation.Evaluation],
                             out_dir: Path) -> list[Figure]:
    """The learning curves of `darlei evaluate` (none without evaluations)."""
    table = evaluation.transfer(run.records, rows)
    lines = {c: v for c, v in evaluation.curves(table, rows).items() if v}
    if not lines:
        return []
    png, svg = plots.learning_curves_figure(lines, Path(out_dir) / "figures" / "evaluation")
    return [Figure(_rel(png, out_dir), _rel(svg, out_dir),
                   "Learning curves on the evaluation tasks: fitness against env steps of each "
                   "agent trained from scratch (the mean over its seeds; the band, their range).")]


def found_thumbs(run: RunData, out_dir: Path) -> dict[str, str]:
    """Agent id -> relative path of the thumbnails present in the report folder."""
    return {r.id: _rel(thumb_path(out_dir, r.id), out_dir) for r in run.records
            if thumb_path(out_dir, r.id).is_file()}


def found_videos(run: RunData, out_dir: Path) -> dict[str, str]:
    """Agent id -> relative path of the films in the report folder; copies in those that
    `darlei render --video` left in the agents' folders (agents/<id>/video.mp4)."""
    out = {}
    for r in run.records:
        path = video_path(out_dir, r.id)
        own = run.layout.agent_dir(r.id) / "video.mp4"
        if not path.is_file() and own.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(own, path)
        if path.is_file():
            out[r.id] = _rel(path, out_dir)
    return out


def _rel(path: Path, out_dir: Path) -> str:
    return Path(path).relative_to(out_dir).as_posix()


def build_report(run: RunData, *, out_dir: Path | None = None, best_k: int = 10,
                 thumbnails: bool = True, compare: Sequence[RunData] = (),
                 pictures: Pictures | None = None) -> Path:
    """Write the figures and index.html of `run`; the path of index.html.

    The page links the thumbnails (unless `thumbnails` is false) and videos present in the
    folder; `pictures` tells why some or all are missing.
    """
    out = Path(out_dir) if out_dir is not None else default_out(run)
    out.mkdir(parents=True, exist_ok=True)
    pictures = pictures or Pictures()
    evals = run.evaluations
    null = null_models(run)
    data = PageData(
        run=run,
        figures=tuple(write_figures(run, out, compare, null)),
        ancestors=tuple(null.ancestors),
        mutations=null.mutations,
        best_k=best_k,
        thumbs=found_thumbs(run, out) if thumbnails else {},
        videos=found_videos(run, out),
        thumb_errors=dict(pictures.thumb_errors),
        video_errors=dict(pictures.video_errors),
        pictures_note=pictures.unavailable,
        evaluations=tuple(evals),
        evaluation_figures=tuple(write_evaluation_figures(run, evals, out)),
    )
    return write_text(out / "index.html", page(data))

"""The figures of `darlei compare`: one series per run, written as PNG and SVG like the report's."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure as MplFigure

from darlei.analysis import nulls, plots
from darlei.analysis.compare import ComparedRun
from darlei.analysis.report_html import Figure


def budget_figure(runs: Sequence[ComparedRun], stem: Path) -> list[Path]:
    """Best fitness so far against env steps spent so far (a step line per run)."""
    fig = MplFigure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    for run, colour in zip(runs, plots._colours(len(runs)), strict=True):
        if run.curve:
            ax.step([p.env_steps for p in run.curve], [p.best for p in run.curve], where="post",
                    color=colour, label=run.label, marker="o", ms=3)
    ax.set(xlabel="env steps spent (all agents done so far, in completion order)",
           ylabel="best fitness so far", title="Best fitness against compute")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return plots.save(fig, stem)


def generations_figure(runs: Sequence[ComparedRun], stem: Path) -> list[Path]:
    """Per generation: best and median fitness, the diversity measures and, where runs have
    species, their number; one line per run."""
    panels = [
        ("best fitness", lambda r: r.stats.best, False),
        ("median fitness", lambda r: r.stats.median, False),
        ("surviving initial ancestors", lambda r: r.stats.surviving_ancestors, True),
        ("distinct body plans", lambda r: r.stats.topologies, True),
        ("mean pairwise genome distance", lambda r: r.stats.mean_distance, False),
    ]
    if any(row.species is not None for run in runs for row in run.rows):
        panels.append(("species", lambda r: r.species, True))
    cols = 3
    fig = MplFigure(figsize=(13, 3.4 * -(-len(panels) // cols)), layout="constrained")
    axes = fig.subplots(-(-len(panels) // cols), cols, squeeze=False).ravel()
    colours = plots._colours(len(runs))
    for ax, (title, value, integer) in zip(axes, panels, strict=False):
        for run, colour in zip(runs, colours, strict=True):
            ys = [np.nan if value(row) is None else value(row) for row in run.rows]
            ax.plot([row.stats.generation for row in run.rows], ys, "-o", ms=4, color=colour,
                    label=run.label)
        ax.set(xlabel="generation", title=title)
        ax.xaxis.get_major_locator().set_params(integer=True)
        if integer:
            ax.set_ylim(bottom=0)
            ax.yaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8)
    return plots.save(fig, stem)


def write_figures(runs: Sequence[ComparedRun], out_dir: Path) -> list[Figure]:
    """The figures under out_dir/figures/, as the page links them."""
    fig_dir = Path(out_dir) / "figures"
    fresh = [r.label for r in runs if not nulls.has_parents(r.run.records)]
    made = [
        (budget_figure(runs, fig_dir / "budget"),
         "Best fitness so far against env steps spent so far: every done agent in completion "
         "order adds its steps (the fair axis when runs spend different budgets)."),
        (generations_figure(runs, fig_dir / "generations"),
         "Fitness and diversity of each generation, one line per run."),
        (plots.cycles_figure({r.label: r.run.records for r in runs}, fig_dir / "cycles"),
         "Fitness, improvement over the initial ancestor and agents, by mutation cycles, one "
         "series per run"
         + (f"; {', '.join(fresh)} (no parents: every agent at 0 cycles) is drawn as the "
            "reference of the first evolved run instead: its mean fitness (dashed) and the "
            "expected best of as many random bodies as that run has at each cycle count "
            "(dotted)." if fresh and len(fresh) < len(runs) else ".")),
    ]
    return [Figure(png.relative_to(out_dir).as_posix(), svg.relative_to(out_dir).as_posix(),
                   caption) for (png, svg), caption in made]

"""The figures of a run (and of several runs side by side), written as PNG and SVG.

Figures are built on `matplotlib.figure.Figure` objects (Agg canvas, no pyplot state), so they
work headless and in worker threads. Every function returns the paths it wrote.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from darlei.analysis import evaluation, frames, mutations, nulls
from darlei.store.records import AgentRecord

FORMATS = ("png", "svg")


def save(fig: Figure, stem: Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write `fig` as stem.png and stem.svg (creating the folder); the written paths."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = stem.with_suffix("." + fmt)
        fig.savefig(path, dpi=110, bbox_inches="tight")
        paths.append(path)
    return paths


def _colours(n: int) -> list[tuple[float, float, float, float]]:
    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def cycles_figure(runs: Mapping[str, Sequence[AgentRecord]], stem: Path) -> list[Path]:
    """Fitness, % improvement and agent count against mutation cycles; one series per run. A
    run without parents (random search) is drawn as the reference of the first evolved run in
    the fitness panel (`nulls.random_reference`): its mean, and the expected best of as many
    random bodies as the evolved run has at each cycle count."""
    fig = Figure(figsize=(13, 3.8), layout="constrained")
    ax_fit, ax_imp, ax_cnt = fig.subplots(1, 3)
    colours = _colours(len(runs))
    evolved = {n: r for n, r in runs.items() if nulls.has_parents(r)}
    fresh = {n: r for n, r in runs.items() if n not in evolved}
    first = next(iter(evolved.values()), None)
    width = 0.8 / max(1, len(evolved) if first is not None else len(runs))
    shown = [n for n in runs if first is None or n in evolved]
    for (name, records), colour in zip(runs.items(), colours, strict=True):
        label = name if len(runs) > 1 else None
        if first is not None and name in fresh:
            ref = nulls.random_reference(first, records)
            if ref is not None:
                ax_fit.axhline(ref.mean, color=colour, ls="--", lw=1.2,
                               label=f"{name}: mean of random bodies")
                xs = sorted(ref.best_of)
                ax_fit.plot(xs, [ref.best_of[c] for c in xs], ":^", color=colour, ms=4,
                            label=f"{name}: best of as many random bodies")
            continue
        k = shown.index(name)
        points = frames.cycle_points(records)
        _cycle_series(ax_fit, [(p.cycles, p.fitness) for p in points], colour, label)
        _cycle_series(ax_imp, [(p.cycles, p.improvement) for p in points
                               if p.improvement is not None], colour, label)
        counts = frames.agents_per_cycle(records)
        xs = np.array(list(counts), dtype=float) + (k - (len(shown) - 1) / 2) * width
        ax_cnt.bar(xs, list(counts.values()), width=width, color=colour, label=label)
    ax_fit.set(xlabel="mutation cycles", ylabel="fitness", title="Fitness")
    ax_imp.set(xlabel="mutation cycles", ylabel="improvement over initial ancestor (%)",
               title="Improvement")
    ax_imp.axhline(0.0, color="0.6", lw=0.8)
    ax_cnt.set(xlabel="mutation cycles", ylabel="agents", title="Agents per mutation cycle")
    ax_cnt.yaxis.get_major_locator().set_params(integer=True)
    for ax in (ax_fit, ax_imp, ax_cnt):
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3)
    if len(runs) > 1:
        ax_fit.legend(fontsize=7)
    return save(fig, stem)


def _cycle_series(ax, pts: list[tuple[int, float]], colour, label: str | None) -> None:
    """Every agent as a dot, and the mean per cycle count as a line."""
    if not pts:
        return
    xs, ys = np.array(pts, dtype=float).T
    ax.scatter(xs, ys, s=12, color=colour, alpha=0.45)
    cyc = np.unique(xs)
    ax.plot(cyc, [ys[xs == c].mean() for c in cyc], "-o", color=colour, ms=4, label=label)


def _positions(records: Sequence[AgentRecord]) -> dict[str, tuple[float, float]]:
    """x = generation spread by creation order within it; y = fitness (failed: below the rest)."""
    fits = [r.fitness for r in records if r.fitness is not None]
    floor = (min(fits) - 0.1 * (max(fits) - min(fits) or 1.0)) if fits else 0.0
    groups: dict[int, list[AgentRecord]] = {}
    for r in sorted(records, key=lambda r: r.created):
        groups.setdefault(r.generation, []).append(r)
    pos = {}
    for g, members in groups.items():
        n = len(members)
        for i, r in enumerate(members):
            dx = 0.0 if n == 1 else 0.6 * (i / (n - 1) - 0.5)
            y = r.fitness if (r.status == "done" and r.fitness is not None) else floor
            pos[r.id] = (g + dx, y)
    return pos


def lineage_figure(records: Sequence[AgentRecord], stem: Path,
                   null: Sequence[nulls.AncestorBand] = ()) -> list[Path]:
    """`lineage_plot` saved as `stem`.png/.svg."""
    return save(lineage_plot(records, null), stem)


def lineage_plot(records: Sequence[AgentRecord],
                 null: Sequence[nulls.AncestorBand] = ()) -> Figure:
    """Every agent's fitness by generation, parent->child lines coloured by initial ancestor;
    the legend keys the markers of the statuses present; below, the surviving initial
    ancestors, beside the range random parents give (`null`)."""
    fig = Figure(figsize=(10, 6.5), layout="constrained")
    ax, ax_anc = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    roots = frames.initial_ancestors(records)
    order = sorted({roots[r.id] for r in records},
                   key=lambda i: next(r.created for r in records if r.id == i))
    colour_of = dict(zip(order, _colours(len(order)), strict=True))
    pos = _positions(records)
    segs, seg_colours = [], []
    for r in records:
        if r.parent_id in pos:
            segs.append([pos[r.parent_id], pos[r.id]])
            seg_colours.append(colour_of[roots[r.id]])
    ax.add_collection(LineCollection(segs, colors=seg_colours, linewidths=1.0, alpha=0.7))
    for status, marker, label in (("done", "o", "done"),
                                  ("failed", "x", "failed (drawn below the rest)"),
                                  ("pending", ".", "pending"), ("running", ".", "running")):
        sel = [r for r in records if r.status == status]
        if sel:
            xy = np.array([pos[r.id] for r in sel])
            ax.scatter(xy[:, 0], xy[:, 1], s=22, marker=marker,
                       c=[colour_of[roots[r.id]] for r in sel], zorder=3)
            ax.scatter([], [], s=22, marker=marker, color="0.35", label=label)  # legend key
    ax.set(ylabel="fitness", title="Lineages (colour: initial ancestor)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    ax.autoscale_view()
    rows = frames.generation_stats(records, descriptor=lambda _: None)
    ax_anc.plot([s.generation for s in rows], [s.surviving_ancestors for s in rows], "-o", ms=4,
                label="this run")
    _null_band(ax_anc, null)
    ax_anc.set(xlabel="generation", ylabel="surviving\ninitial ancestors")
    ax_anc.set_ylim(bottom=0)
    ax_anc.yaxis.get_major_locator().set_params(integer=True)
    ax_anc.xaxis.get_major_locator().set_params(integer=True)
    ax_anc.grid(alpha=0.3)
    return fig


def _null_band(ax, null: Sequence[nulls.AncestorBand]) -> None:
    """The random-parents range of surviving ancestors (central 95 %, dashed: median)."""
    if not null:
        return
    gens = [b.generation for b in null]
    ax.fill_between(gens, [b.low for b in null], [b.high for b in null], color="0.5",
                    alpha=0.25, lw=0, label="random parents (95 % of simulated runs)")
    ax.plot(gens, [b.median for b in null], "--", color="0.4", lw=1)
    ax.legend(fontsize=7)


def generations_figure(rows: Sequence[frames.GenerationStats], stem: Path) -> list[Path]:
    """Best and median fitness of each generation's done agents."""
    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.subplots()
    rows = [s for s in rows if s.best is not None]
    gens = [s.generation for s in rows]
    ax.plot(gens, [s.best for s in rows], "-o", label="best", ms=4)
    ax.plot(gens, [s.median for s in rows], "-s", label="median", ms=4)
    ax.set(xlabel="generation", ylabel="fitness", title="Fitness per generation")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.legend()
    ax.grid(alpha=0.3)
    return save(fig, stem)


def diversity_figure(rows: Sequence[frames.GenerationStats], stem: Path,
                     null: Sequence[nulls.AncestorBand] = ()) -> list[Path]:
    """Surviving ancestors (beside random parents' range, `null`), distinct topologies and
    mean genome distance per generation."""
    fig = Figure(figsize=(12, 3.6), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True)
    gens = [s.generation for s in rows]
    series = [
        ([s.surviving_ancestors for s in rows], "initial ancestors", "Surviving initial ancestors"),
        ([s.topologies for s in rows], "distinct topologies", "Distinct body topologies"),
        ([np.nan if s.mean_distance is None else s.mean_distance for s in rows],
         "mean pairwise distance", "Genome distance (0 = identical)"),
    ]
    for ax, (ys, ylabel, title) in zip(axes, series, strict=True):
        ax.plot(gens, ys, "-o", ms=4, label="this run")
        if ylabel == "initial ancestors":
            _null_band(ax, null)
        ax.set(xlabel="generation", ylabel=ylabel, title=title)
        ax.set_ylim(bottom=0)
        ax.xaxis.get_major_locator().set_params(integer=True)
        if ylabel != "mean pairwise distance":
            ax.yaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3)
    return save(fig, stem)


def mutation_effects_figure(analysis: mutations.MutationAnalysis, stem: Path) -> list[Path]:
    """Child minus parent of every scored child, one column of points per operator with its
    mean (bar) and, where the run's noise was measured, the band neutral mutations give
    (grey): against the parent's run fitness, and against its retrained mean when the
    parents were retrained (a second panel). The paper's "most mutations are harmful"."""
    panels = [("child - parent's run fitness", analysis.run_deltas, analysis.against_run)]
    if analysis.retrained_deltas:
        panels.append(("child - parent's retrained mean", analysis.retrained_deltas,
                       analysis.against_retrained))
    ops = sorted({d.operator for d in analysis.run_deltas})
    fig = Figure(figsize=(max(5.0, 1.1 * len(ops) + 2) * len(panels), 4), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False, sharey=True).ravel()
    for ax, (title, deltas, effects) in zip(axes, panels, strict=True):
        rng = np.random.default_rng(0)  # a fixed jitter: the same run draws the same picture
        by = {e.operator: e for e in effects}
        for x, op in enumerate(ops):
            ys = np.array([d.value for d in deltas if d.operator == op])
            band = by[op].band if op in by else None
            if band is not None:
                ax.fill_between([x - 0.4, x + 0.4], band.low, band.high, color="0.5", alpha=0.3,
                                lw=0, label="neutral: 95 % of the mean" if x == 0 else None)
            if len(ys):
                ax.scatter(x + rng.uniform(-0.25, 0.25, len(ys)), ys, s=9, alpha=0.5)
                ax.plot([x - 0.35, x + 0.35], [ys.mean()] * 2, color="k", lw=2)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_xticks(range(len(ops)), ops, rotation=30, ha="right")
        ax.set(title=f"{title} (bar: mean)")
        ax.grid(alpha=0.3, axis="y")
        if any(e.band is not None for e in effects):
            ax.legend(fontsize=7)
    axes[0].set(ylabel="fitness difference")
    return save(fig, stem)


def sweep_figure(rows: Sequence[Mapping[str, object]], parameter: str, stem: Path,
                 xlabel: str | None = None, log2_x: bool = False) -> list[Path]:
    """Fitness and training time against the swept value (the paper's figures 3 and 4).

    `rows` are sweep results with keys parameter, 'creature', 'fitness', 'train_wall_s' (and
    optionally 'tick', the tick label); each creature is one thin line, the mean a thick one.
    """
    fig = Figure(figsize=(10, 3.8), layout="constrained")
    ax_fit, ax_time = fig.subplots(1, 2)
    done = [r for r in rows if r.get("fitness") is not None]
    values = sorted({float(r[parameter]) for r in done})
    for key, ax, ylabel in (("fitness", ax_fit, "fitness"),
                            ("train_wall_s", ax_time, "training time (s)")):
        for creature in sorted({str(r["creature"]) for r in done}):
            pts = sorted((float(r[parameter]), float(r[key])) for r in done
                         if r["creature"] == creature)
            ax.plot(*zip(*pts, strict=True), "-o", ms=3, lw=0.8, alpha=0.5, label=creature)
        means = [np.mean([float(r[key]) for r in done if float(r[parameter]) == v])
                 for v in values]
        ax.plot(values, means, "-o", color="k", lw=2.2, label="mean")
        ax.set(xlabel=xlabel or parameter, ylabel=ylabel)
        if log2_x:
            ax.set_xscale("log", base=2)
        labels = {float(r[parameter]): str(r.get("tick", f"{float(r[parameter]):g}"))
                  for r in done}
        ax.set_xticks(values, [labels[v] for v in values])
        ax.minorticks_off()
        ax.grid(alpha=0.3)
    ax_fit.legend(fontsize=7)
    ax_fit.set_title("Fitness")
    ax_time.set_title("Training time")
    return save(fig, stem)


def learning_curves_figure(curves: Mapping[tuple[str, int], Sequence[evaluation.Curve]],
                           stem: Path) -> list[Path]:
    """`darlei evaluate`: fitness against env steps, one panel per task and budget, one line
    per agent (the mean over its seeds; the band, their range)."""
    columns = list(curves)
    per_row = min(3, max(1, len(columns)))
    rows = (len(columns) + per_row - 1) // per_row
    fig = Figure(figsize=(4.6 * per_row, 3.6 * rows), layout="constrained")
    axes = fig.subplots(rows, per_row, squeeze=False).ravel()
    agents = list(dict.fromkeys(c.agent_id for lines in curves.values() for c in lines))
    colour_of = dict(zip(agents, _colours(len(agents)), strict=True))
    for ax, (task, steps) in zip(axes, columns, strict=False):
        for c in curves[(task, steps)]:
            label = c.agent_id + (f" ({c.seeds} seeds)" if c.seeds > 1 else "")
            ax.plot(c.env_steps, c.mean, "-", color=colour_of[c.agent_id], lw=1.4, label=label)
            if c.seeds > 1:
                ax.fill_between(c.env_steps, c.low, c.high, color=colour_of[c.agent_id],
                                alpha=0.15, lw=0)
        ax.set(xlabel="env steps", ylabel="fitness", title=f"{task} ({steps:,} env steps)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[len(columns):]:
        ax.set_visible(False)
    return save(fig, stem)

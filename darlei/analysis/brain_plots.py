"""The figure of a run's population brain (evolution.brain=shared): what it knows, over the run."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

from darlei.analysis.brain import ProbePoint, StartRow
from darlei.analysis.plots import save


def brain_figure(curve: Sequence[ProbePoint], rows: Sequence[StartRow], stem: Path) -> list[Path]:
    """Left: the brain's zero-shot fitness on the held-out bodies against the env steps merged
    into it (mean and range). Right: every agent's zero-shot fitness (the brain on its body
    before fine-tuning) and its fitness after, by creation order."""
    fig = Figure(figsize=(11, 3.8), layout="constrained")
    ax_probe, ax_agents = fig.subplots(1, 2)
    if curve:
        xs = [p.env_steps / 1e6 for p in curve]
        ax_probe.fill_between(xs, [p.low for p in curve], [p.high for p in curve], alpha=0.25)
        ax_probe.plot(xs, [p.mean for p in curve], "-o", ms=4)
    ax_probe.set(xlabel="env steps merged into the brain (M)", ylabel="zero-shot fitness",
                 title="Brain on held-out bodies (mean, range)")
    zs = [(r.created, r.zero_shot) for r in rows if r.zero_shot is not None]
    fit = [(r.created, r.fitness) for r in rows if r.fitness is not None]
    if zs:
        ax_agents.scatter(*zip(*zs, strict=True), s=8, alpha=0.6, label="zero-shot (start)")
    if fit:
        ax_agents.scatter(*zip(*fit, strict=True), s=8, alpha=0.6, label="after fine-tuning")
    ax_agents.set(xlabel="agent (creation order)", ylabel="fitness",
                  title="Each agent: from the brain, and after")
    if zs or fit:
        ax_agents.legend(loc="best", fontsize=8)
    for ax in (ax_probe, ax_agents):
        ax.grid(alpha=0.3)
    return save(fig, stem)

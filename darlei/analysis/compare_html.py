"""The HTML of `darlei compare`: the run report's style, static markup, relative links only."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from darlei.analysis.compare import ComparedRun, equal_steps, selection_of, wall_time
from darlei.analysis.report_html import CSS, Figure, _e, _figures, _fmt
from darlei.analysis.rundata import status_line
from darlei.config.compare import show
from darlei.formatting import duration


def _steps(n: int) -> str:
    return f"{n:,}"


def _runs(runs: Sequence[ComparedRun]) -> str:
    steps, at = equal_steps([c.curve for c in runs])
    equal = "–" if steps is None else _steps(steps)
    head = ("<tr><th>run</th><th>state</th><th>selection</th><th>seed</th><th>done</th>"
            "<th>failed</th><th>best fitness</th><th>env steps</th><th>wall time</th>"
            f"<th>best fitness within {equal} env steps (the least any run spent)</th></tr>")
    body = []
    for i, c in enumerate(runs):
        recs = c.run.records
        fits = [r.fitness for r in recs if r.status == "done" and r.fitness is not None]
        body.append(
            f'<tr><td><a href="#run-{i}">{_e(c.label)}</a></td><td>{_e(status_line(c.run))}</td>'
            f"<td>{_e(selection_of(c.run))}</td><td class=num>{c.run.config.seed}</td>"
            f"<td class=num>{sum(r.status == 'done' for r in recs)}</td>"
            f"<td class=num>{sum(r.status == 'failed' for r in recs)}</td>"
            f"<td class=num>{_fmt(max(fits) if fits else None)}</td>"
            f"<td class=num>{_steps(sum(r.env_steps or 0 for r in recs))}</td>"
            f"<td class=num>{_e(duration(wall_time(c)))}</td>"
            f"<td class=num>{_fmt(at[i])}</td></tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _differences(runs: Sequence[ComparedRun], diffs: Sequence[tuple[str, tuple[Any, ...]]]
                 ) -> str:
    if len(runs) < 2:
        return ("<p>Only one run is shown, so there is no other config to compare with: "
                "<code>darlei compare</code> sets two or more runs side by side "
                "(<code>darlei report RUN_DIR</code> shows one run in full).</p>")
    if not diffs:
        return "<p>The runs' configs are identical.</p>"
    head = "<tr><th>config field</th>" + "".join(f"<th>{_e(c.label)}</th>" for c in runs) + "</tr>"
    body = "".join(
        f"<tr><td><code>{_e(path)}</code></td>"
        + "".join(f"<td>{_e('–' if v is None else show(v))}</td>" for v in values) + "</tr>"
        for path, values in diffs)
    return f'<table id="differences">{head}{body}</table>'


def _generations(c: ComparedRun) -> str:
    species = any(row.species is not None for row in c.rows)
    head = ("<tr><th>generation</th><th>agents</th><th>done</th><th>failed</th><th>best</th>"
            "<th>median</th><th>surviving initial ancestors</th><th>distinct body plans</th>"
            "<th>mean genome distance</th>" + ("<th>species</th>" if species else "")
            + "<th>env steps</th><th>env steps so far</th><th>wall time so far</th></tr>")
    rows = []
    for row in c.rows:
        s = row.stats
        rows.append(
            f"<tr><td class=num>{s.generation}</td><td class=num>{s.agents}</td>"
            f"<td class=num>{s.done}</td><td class=num>{s.failed}</td>"
            f"<td class=num>{_fmt(s.best)}</td><td class=num>{_fmt(s.median)}</td>"
            f"<td class=num>{s.surviving_ancestors}</td><td class=num>{s.topologies}</td>"
            f"<td class=num>{_fmt(s.mean_distance, 3)}</td>"
            + (f"<td class=num>{_fmt(row.species, 0)}</td>" if species else "")
            + f"<td class=num>{_steps(row.env_steps)}</td>"
            f"<td class=num>{_steps(row.cumulative_env_steps)}</td>"
            f"<td class=num>{_e(duration(row.wall_s))}</td></tr>")
    if not rows:
        return "<p>No agent yet.</p>"
    return f"<table>{head}{''.join(rows)}</table>"


def _brains(runs: Sequence[ComparedRun]) -> str:
    """The population brain of each brain run: its agents' zero-shot fitness and after, its
    zero-shot fitness on its held-out bodies at the first and the last probe."""
    from darlei.analysis import brain

    rows = []
    for c in runs:
        if not c.run.brain_versions:
            continue
        s = brain.summary(c.run.records, c.run.brain_versions, c.run.brain_probes)
        steps = _steps(int(s["env_steps"])) if s["env_steps"] is not None else "-"
        rows.append(f"<tr><td>{_e(c.label)}</td><td class=num>{s['versions']}</td>"
                    f"<td class=num>{_fmt(s['mean_zero_shot'], 3)}</td>"
                    f"<td class=num>{_fmt(s['mean_fitness'], 3)}</td>"
                    f"<td class=num>{_fmt(s['first_probe'], 3)}</td>"
                    f"<td class=num>{_fmt(s['last_probe'], 3)}</td>"
                    f"<td class=num>{steps}</td></tr>")
    if not rows:
        return "<p>No run has a population brain.</p>"
    return ("<table><tr><th>run</th><th>brain versions</th><th>agents' zero-shot (mean)</th>"
            "<th>after fine-tuning (mean)</th><th>held-out zero-shot, first probe</th>"
            "<th>last probe</th><th>env steps merged</th></tr>" + "".join(rows) + "</table>")


def page(runs: Sequence[ComparedRun], diffs: Sequence[tuple[str, tuple[Any, ...]]],
         figures: Sequence[Figure]) -> str:
    """The complete index.html of a comparison."""
    names = ", ".join(c.label for c in runs)
    sections = "".join(
        f'<h3 id="run-{i}">{_e(c.label)}</h3><p>{_e(str(c.run.layout.run_dir))}: '
        f"{_e(status_line(c.run))}</p>{_generations(c)}" for i, c in enumerate(runs))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>darlei comparison: {_e(names)}</title>
<style>{CSS}</style></head><body>
<h1>darlei comparison of {len(runs)} runs</h1>
<h2>Runs</h2>{_runs(runs)}
<h2>Config differences</h2>{_differences(runs, diffs)}
<h2>Figures</h2>{_figures(tuple(figures))}
<h2>Population brains</h2>{_brains(runs)}
<h2>Generations</h2><p>Per run and generation, over the agents created in it. Env steps: what
its agents trained for (failed agents record none); so far: this and the earlier generations;
wall time so far: from the run's first agent to the last agent of this or an earlier generation
finishing.</p>{sections}
</body></html>
"""

"""The HTML of the run report: static markup and inline CSS, no script, relative links only.

`page` takes a `PageData`, plain values the report gathered (the run, its figures, the pictures
found in the report folder and why any are missing), so the markup knows nothing of how they
were made.
"""

from __future__ import annotations

import html
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

from darlei import config as cfg
from darlei.analysis import evaluation, frames, mutations, nulls
from darlei.analysis.noise import flip_rate, fresh_lottery, lottery_rate, spreads
from darlei.analysis.rundata import RunData, status_line
from darlei.formatting import number
from darlei.store.records import AgentRecord, hardware, hardware_line


@dataclass(frozen=True)
class Figure:
    """One figure of the report, paths relative to the report folder."""

    png: str
    """The PNG shown in the page."""
    svg: str
    """The same figure as SVG (linked)."""
    caption: str
    """What it shows."""


@dataclass(frozen=True)
class PageData:
    """Everything index.html shows."""

    run: RunData
    """The run reported."""
    figures: tuple[Figure, ...]
    """The figures, in page order."""
    best_k: int
    """Rows of the best-agents table."""
    thumbs: Mapping[str, str] = field(default_factory=dict)
    """Agent id -> thumbnail path (relative to the report folder)."""
    videos: Mapping[str, str] = field(default_factory=dict)
    """Agent id -> video path (relative)."""
    thumb_errors: Mapping[str, str] = field(default_factory=dict)
    """Agent id -> why it has no thumbnail (its MJCF could not be built, say)."""
    video_errors: Mapping[str, str] = field(default_factory=dict)
    """Agent id -> why its film failed."""
    pictures_note: str | None = None
    """Why pictures and videos were left out, and how to get them (None: they were not)."""
    evaluations: tuple[evaluation.Evaluation, ...] = ()
    """Trainings of chosen agents on evaluation tasks (`darlei evaluate`), if any."""
    evaluation_figures: tuple[Figure, ...] = ()
    """Their learning curves."""
    ancestors: tuple[nulls.AncestorBand, ...] = ()
    """Surviving initial ancestors with random parents, per generation (none: no parents)."""
    mutations: mutations.MutationAnalysis | None = None
    """Mutation effects with their neutral bands (None: computed from the records alone)."""


CSS = """
body { font: 14px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222;
       padding: 0 1em; }
h1 { margin-bottom: .2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: .6em 0; }
th, td { border: 1px solid #ddd; padding: 3px 8px; text-align: left; vertical-align: middle; }
th { background: #f4f4f4; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { color: #555; }
img.thumb { width: 120px; height: 90px; border: 1px solid #ddd; background: #eee; }
.status-failed { color: #b00020; } .status-running, .status-pending { color: #996800; }
.lineage a { text-decoration: none; }
ul.tree, ul.tree ul { list-style: none; margin: 0; padding-left: 1.6em; }
ul.tree li { position: relative; padding: 2px 0; }
ul.tree li::before { content: ""; position: absolute; left: -1em; top: 0; bottom: 0;
                     border-left: 1px solid #bbb; }
ul.tree li::after { content: ""; position: absolute; left: -1em; top: 1.4em; width: .9em;
                    border-top: 1px solid #bbb; }
ul.tree > li::before, ul.tree > li::after { display: none; }
.node { display: inline-flex; gap: .5em; align-items: center; border: 1px solid #ddd;
        border-radius: 4px; padding: 2px 6px; background: #fafafa; }
.node img { width: 64px; height: 48px; }
.node:target { outline: 2px solid #e07020; }
pre { background: #f7f7f7; padding: 1em; overflow-x: auto; }
.note { background: #fff6dd; border: 1px solid #e0c060; border-radius: 4px; padding: .6em 1em; }
"""


def _e(x: object) -> str:
    return html.escape(str(x))


def _fmt(x: float | None, digits: int = 2) -> str:
    return number(x, digits, missing="–")


def _thumb(d: PageData, agent_id: str, cls: str = "thumb") -> str:
    if agent_id in d.thumbs:
        return f'<img class="{cls}" src="{_e(d.thumbs[agent_id])}" alt="agent {_e(agent_id)}">'
    why = d.thumb_errors.get(agent_id) or d.pictures_note or "no picture"
    return f'<span title="{_e(why)}">(no picture)</span>'


def _link(agent_id: str) -> str:
    return f'<a href="#agent-{_e(agent_id)}">{_e(agent_id)}</a>'


def _summary(run: RunData) -> str:
    c = run.config
    done = [r for r in run.records if r.status == "done" and r.fitness is not None]
    best = max(done, key=lambda r: r.fitness) if done else None
    train_s = sum(r.measured("wall_s") or 0.0 for r in run.records)
    steps = sum(r.env_steps or 0 for r in run.records)
    created = (time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(run.created_at))
               if run.created_at else "–")
    rows = [
        ("status", status_line(run)),
        ("run directory", str(run.layout.run_dir)),
        ("created", created),
        ("seed", c.seed),
        ("population P / children per generation T / generations",
         f"{c.evolution.population} / {c.evolution.tournaments_per_generation} / "
         f"{c.evolution.generations}"),
        ("envs x horizon, env steps per agent",
         f"{c.task.num_envs} x {c.ppo.horizon}, {c.train.total_steps:,}"),
        ("env radius, collisions", f"{c.task.env_radius:g} m, {'on' if c.task.collisions else 'off'}"),
        ("best agent", "–" if best is None else f"{_link(best.id)} (fitness {best.fitness:.2f})"),
        ("training time, env steps (all agents)", f"{train_s / 3600:.2f} h, {steps:,}"),
        ("trained on (chip, precision)", hardware_line(hardware(run.records)) or "–"),
    ]
    body = "".join(f"<tr><th>{_e(k)}</th><td>{v if k == 'best agent' else _e(v)}</td></tr>"
                   for k, v in rows)
    return f"<table>{body}</table>"


def _figures(figures: tuple[Figure, ...]) -> str:
    return "".join(
        f'<figure><img src="{_e(f.png)}" alt="{_e(f.caption)}"><figcaption>{_e(f.caption)} '
        f'(<a href="{_e(f.svg)}">SVG</a>)</figcaption></figure>' for f in figures)


def _generations(recs: list[AgentRecord],
                 ancestors: tuple[nulls.AncestorBand, ...] = ()) -> str:
    null = {b.generation: b for b in ancestors}
    head = ("<tr><th>generation</th><th>agents</th><th>done</th><th>failed</th><th>best</th>"
            "<th>median</th><th>surviving initial ancestors</th>"
            + ("<th>with random parents (95 %)</th>" if null else "")
            + "<th>distinct topologies</th><th>mean genome distance</th></tr>")

    def band(g: int) -> str:
        if not null:
            return ""
        b = null.get(g)
        return (f"<td class=num>{b.low:.0f}–{b.high:.0f} (median {b.median:.0f})</td>"
                if b is not None else "<td class=num>–</td>")

    body = "".join(
        f"<tr><td class=num>{s.generation}</td><td class=num>{s.agents}</td>"
        f"<td class=num>{s.done}</td><td class=num>{s.failed}</td>"
        f"<td class=num>{_fmt(s.best)}</td><td class=num>{_fmt(s.median)}</td>"
        f"<td class=num>{s.surviving_ancestors}</td>{band(s.generation)}"
        f"<td class=num>{s.topologies}</td><td class=num>{_fmt(s.mean_distance, 3)}</td></tr>"
        for s in frames.generation_stats(recs))
    note = (f"<p>With random parents: the run's schedule (its aging windows, children and "
            f"generations) replayed {nulls.NULL_RUNS} times with each child's parent drawn "
            "uniformly from its window instead of by tournament (seeded from the run's seed); "
            "fewer surviving ancestors than that range is selection's doing, not the "
            "schedule's.</p>" if null else "")
    return f"<table>{head}{body}</table>{note}"


def _effects_table(rows: list[mutations.Effect]) -> str:
    banded = any(m.band is not None for m in rows)
    head = ("<tr><th>mutation</th><th>children</th><th>parents</th><th>mean child - parent</th>"
            "<th>standard error (clustered by parent)</th><th>median</th>"
            "<th>worse than the parent</th>"
            + ("<th>neutral: mean (95 %)</th><th>neutral: worse (95 %)</th>" if banded else "")
            + "</tr>")

    def band(b: mutations.Band | None, pct: bool = False) -> str:
        if b is None:
            return "<td class=num>–</td>"
        if pct:
            return f"<td class=num>{100 * b.low:.0f}–{100 * b.high:.0f} %</td>"
        return f"<td class=num>{_fmt(b.low, 3)} to {_fmt(b.high, 3)}</td>"

    def mean(m: mutations.Effect) -> str:
        outside = m.band is not None and not m.band.holds(m.mean)
        return f"<b>{_fmt(m.mean, 3)}</b>" if outside else _fmt(m.mean, 3)

    body = "".join(
        f"<tr><td>{_e(m.operator)}</td><td class=num>{m.children}</td>"
        f"<td class=num>{m.parents}</td><td class=num>{mean(m)}</td>"
        f"<td class=num>{_fmt(m.se, 3)}</td><td class=num>{_fmt(m.median, 3)}</td>"
        f"<td class=num>{100 * m.worse:.0f} %</td>"
        + ((band(m.band) + band(m.worse_band, True)) if banded else "") + "</tr>"
        for m in rows)
    return f"<table>{head}{body}</table>"


def _mutation_effects(d: PageData) -> str:
    m = d.mutations or mutations.analyse(d.run.records, d.run.retrains, d.run.config)
    if not m.run_deltas:
        return ("<p>No child with a fitness has a parent with one (random search makes no "
                "children of parents; an evolution shows them once its first children train).</p>")
    noise = (f"The run's training noise, from {m.noise.bodies} bodies retrained twice or more: "
             f"sd {_fmt(m.noise.sd, 3)} per training. The neutral columns: where each figure "
             "falls if every mutation were neutral (the child's true fitness its parent's) and "
             f"only that luck acted, 95 % of {mutations.NEUTRAL_RUNS} simulated runs; a mean in "
             "bold lies outside it." if m.noise is not None else
             "No neutral band: no body was retrained twice, so the run's training noise is not "
             "measured (<code>darlei noise RUN_DIR --agents best:10 --seeds 2</code>).")
    out = ("<p>Fitness of each child minus its parent's fitness in the run, by the mutation that "
           "made it (the paper: the average mutation is harmful, and evolution advances through "
           "the few that help). A parent is a tournament winner, so its one training was luckier "
           "than its body: this comparison leans towards \"harmful\" even for neutral "
           "mutations; its neutral band simulates the tournaments that chose the parents "
           "(aging tournament only).</p>" + _effects_table(m.against_run))
    if m.against_retrained:
        out += ("<h3>Against the retrained parent</h3><p>Each child minus the mean of its "
                f"parent's retrainings with new seeds ({m.retrained_parents} parents, "
                "<code>darlei noise</code>): unselected, so the tournament's luck is out of it. "
                "Children of one parent share its retrained mean, hence the standard errors "
                "clustered by parent.</p>" + _effects_table(m.against_retrained))
    else:
        out += ("<p>The parents are not retrained: <code>darlei noise RUN_DIR --agents "
                "ID,ID,... --seeds 2</code> with the parents' ids adds the comparison against "
                "their retrained fitness.</p>")
    return out + f"<p>{noise}</p>"


def _best(d: PageData) -> str:
    recs = d.run.records
    index = frames.by_id(recs)
    cycles, imp = frames.mutation_cycles(recs), frames.improvements(recs)
    rows = []
    for rank, r in enumerate(frames.best_agents(recs, d.best_k), 1):
        chain = " → ".join(f"{_link(i)} ({_fmt(index[i].fitness)})"
                           for i in frames.lineage(recs, r.id))
        video = (f'<a href="{_e(d.videos[r.id])}">video</a>' if r.id in d.videos else
                 f'<span title="{_e(d.video_errors[r.id])}">failed</span>'
                 if r.id in d.video_errors else
                 '<span title="not filmed: darlei report --videos K films the K best">–</span>')
        rows.append(
            f"<tr><td class=num>{rank}</td><td>{_thumb(d, r.id)}</td><td>{_link(r.id)}</td>"
            f"<td class=num>{_fmt(r.fitness)}</td><td class=num>{_fmt(r.measured('forward_speed'))}</td>"
            f"<td class=num>{r.generation}</td><td class=num>{cycles[r.id]}</td>"
            f"<td class=num>{_fmt(imp[r.id], 1)}</td><td class=lineage>{chain}</td>"
            f"<td>{video}</td></tr>")
    if not rows:
        return "<p>No agent has finished training yet.</p>"
    head = ("<tr><th>#</th><th>picture</th><th>agent</th><th>fitness</th><th>speed (m/s)</th>"
            "<th>generation</th><th>mutation cycles</th><th>improvement (%)</th>"
            "<th>lineage (fitness)</th><th>video</th></tr>")
    return f"<table>{head}{''.join(rows)}</table>{_no_videos(d)}"


def _no_videos(d: PageData) -> str:
    """Why the video column is empty: films are made only when asked (they take seconds each)
    or could not be made (the note at the top then says why)."""
    if d.videos or d.video_errors or d.pictures_note is not None:
        return ""
    return ("<p>No videos in this report: <code>darlei report</code> films none unless asked, "
            "since each film replays a trained policy (seconds each). <code>darlei report "
            "RUN_DIR --videos K</code> films the K best agents; <code>darlei render RUN_DIR "
            "--agent ID --video FILE.mp4</code> films one.</p>")


def _measures(recs: list[AgentRecord]) -> str:
    names, matrix, n = frames.measure_agreement(recs)
    if len(names) < 2:
        return ("<p>Only one fitness measure was recorded (set <code>train.eval_episodes</code> "
                "for a deterministic evaluation of every agent).</p>")
    head = "<tr><th></th>" + "".join(f"<th>{_e(m)}</th>" for m in names) + "</tr>"
    body = "".join(f"<tr><th>{_e(a)}</th>" + "".join(
        f"<td class=num>{_fmt(v)}</td>" for v in row) + "</tr>" for a, row in zip(
        names, matrix, strict=True))
    return (f"<p>Spearman rank correlation between the measures over the {n} finished agents "
            "(1: they rank the bodies alike; tournaments would pick the same winners). "
            "<code>fitness</code> is the tournament key (train.fitness).</p>"
            f"<table>{head}{body}</table>")


def _noise(d: PageData) -> str:
    agents = spreads(d.run.records, d.run.retrains)
    if not agents:
        return ("<p>Not measured. <code>darlei noise RUN_DIR --agents best:4 --seeds 2</code> "
                "retrains chosen agents with other seeds; their spread shows here.</p>")
    rows = "".join(
        f"<tr><td>{_link(a.agent_id)}</td><td class=num>{_fmt(a.run_fitness, 3)}</td>"
        f"<td class=num>{', '.join(_fmt(f, 3) for f in a.retrains)}</td>"
        f"<td class=num>{_fmt(a.mean, 3)}</td><td class=num>{_fmt(a.sd, 3)}</td></tr>"
        for a in agents)
    k = d.run.config.evolution.participants
    flips, luck = flip_rate(agents, k), lottery_rate(agents, k)
    return ("<table><tr><th>agent</th><th>fitness in the run</th><th>retrained (other seeds)"
            "</th><th>mean</th><th>sd</th></tr>" + rows + "</table>"
            f"<p>Tournament flip rate among them: <b>{_fmt(flips)}</b>; a lottery gives "
            f"<b>{_fmt(luck)}</b>. The rate is how often a {k}-way tournament of these agents "
            "(drawn with replacement, as the engine does) would pick another winner had each "
            "been trained with another seed; 0: never. The lottery is the same measurement "
            "with every training's fitness pure luck, for these agents and their number of "
            f"trainings ({_fmt(fresh_lottery(len(agents), k))} with fresh trainings only). "
            "Agents chosen as the fittest were picked for their luck too, so a rate above the "
            "lottery means their ranking in the run did not survive retraining.</p>")


def _mean_sd(mean: float, sd: float, lead: bool) -> str:
    text = _fmt(mean, 3) + ("" if math.isnan(sd) else f" ± {_fmt(sd, 3)}")
    return f"<b>{text}</b>" if lead else text


def _evaluation_cell(table: evaluation.Transfer, agent_id: str,
                     column: evaluation.Column) -> str:
    c = table.cell(agent_id, column)
    if c is None:
        return "<td class=num>–</td><td class=num>–</td>"
    left = [f"{c.failed} failed"] * bool(c.failed) + [f"{c.pending} to train"] * bool(c.pending)
    note = f' <span class="status-failed">({", ".join(left)})</span>' if left else ""
    n = f" <small>({len(c.fitness)})</small>" if len(c.fitness) != 1 else ""
    fit = _mean_sd(c.fitness_mean, c.fitness_sd, table.leader(column, "fitness") == agent_id)
    auc = _mean_sd(c.auc_mean, c.auc_sd, table.leader(column, "auc") == agent_id)
    return f"<td class=num>{fit}{n}{note}</td><td class=num>{auc}</td>"


def _evaluation(d: PageData) -> str:
    if not d.evaluations:
        return ("<p>Not measured. <code>darlei evaluate RUN_DIR --tasks flat,variable --agents "
                "best:3 --steps 1e6 --seeds 2</code> trains chosen agents from scratch on other "
                "tasks; how well and how fast they learn shows here.</p>")
    table = evaluation.transfer(d.run.records, d.evaluations)
    top = "".join(f"<th colspan=2>{_e(t)} ({s:,} env steps)</th>" for t, s in table.columns)
    sub = "<th>fitness reached</th><th>learning speed (AUC)</th>" * len(table.columns)
    rows = "".join(
        f"<tr><td>{_link(a)}</td><td class=num>{_fmt(table.run_fitness.get(a), 3)}</td>"
        + "".join(_evaluation_cell(table, a, col) for col in table.columns) + "</tr>"
        for a in table.agents)
    return ("<p>Each agent's body trained from scratch on each task (the run's config with "
            "<code>task.world</code> set to the task), mean ± sd over its seeds (their number in "
            "brackets when not one). <i>Fitness reached</i>: the run's fitness measure at the end "
            "of the training; <i>learning speed</i>: the area under the learning curve, the mean "
            "fitness over the training's updates (higher: it learned sooner). The best of each "
            "column is in bold.</p>"
            f"<table><tr><th rowspan=2>agent</th><th rowspan=2>fitness in the run</th>{top}</tr>"
            f"<tr>{sub}</tr>{rows}</table>{_figures(d.evaluation_figures)}")


def _brain(run: RunData) -> str:
    """The population brain's figures (a brain run only)."""
    from darlei.analysis import brain

    if not run.brain_versions:
        return "<p>No population brain (evolution.brain=none).</p>"
    s = brain.summary(run.records, run.brain_versions, run.brain_probes)
    rows = "".join(f"<tr><td class=num>{g.generation}</td><td class=num>{g.agents}</td>"
                   f"<td class=num>{_fmt(g.zero_shot, 3)}</td><td class=num>{_fmt(g.fitness, 3)}"
                   "</td></tr>" for g in brain.by_generation(brain.start_rows(run.records)))
    curve = "".join(f"<tr><td class=num>v{p.version:05d}</td><td class=num>{p.merged}</td>"
                    f"<td class=num>{p.env_steps / 1e6:.1f}M</td><td class=num>{_fmt(p.mean, 3)}"
                    f"</td><td class=num>{_fmt(p.low, 3)} to {_fmt(p.high, 3)}</td>"
                    f"<td class=num>{p.bodies}</td></tr>"
                    for p in brain.probe_curve(run.brain_versions, run.brain_probes))
    damaged = f"; {s['damaged']} damaged" if s["damaged"] else ""
    return (f"<p>{s['versions']} versions{damaged}; {s['agents']} agents started from it: mean "
            f"zero-shot fitness {_fmt(s['mean_zero_shot'], 3)}, after fine-tuning "
            f"{_fmt(s['mean_fitness'], 3)}.</p>"
            "<table><tr><th>generation</th><th>agents</th><th>zero-shot (mean)</th>"
            f"<th>after fine-tuning (mean)</th></tr>{rows}</table>"
            "<p>On the held-out bodies (random creatures that never train):</p>"
            "<table><tr><th>version</th><th>trainings merged</th><th>env steps merged</th>"
            "<th>zero-shot (mean)</th><th>range</th><th>bodies</th></tr>"
            f"{curve}</table>")


def _unfinished(recs: list[AgentRecord]) -> str:
    bad = [r for r in recs if r.status != "done"]
    if not bad:
        return "<p>Every agent finished training.</p>"
    rows = "".join(
        f"<tr><td>{_link(r.id)}</td><td class='status-{_e(r.status)}'>{_e(r.status)}</td>"
        f"<td class=num>{r.generation}</td><td>{_e(r.parent_id or '–')}</td>"
        f"<td class=num>{r.attempts}</td><td>{_e(r.failure or '')}</td></tr>" for r in bad)
    return ("<table><tr><th>agent</th><th>status</th><th>generation</th><th>parent</th>"
            f"<th>attempts</th><th>reason</th></tr>{rows}</table>")


def _tree(d: PageData) -> str:
    recs = d.run.records
    kids = frames.children(recs)
    index = frames.by_id(recs)

    def node(agent_id: str, depth: int) -> str:
        r = index[agent_id]
        label = (f'<span class="node" id="agent-{_e(r.id)}">{_thumb(d, r.id, "")}'
                 f"<span><b>{_e(r.id)}</b> gen {r.generation}<br>"
                 f"<span class='status-{_e(r.status)}'>"
                 f"{_fmt(r.fitness) if r.status == 'done' else _e(r.status)}</span>"
                 f"{' · ' + _e(r.mutation) if r.mutation else ''}</span></span>")
        sub = "".join(node(c, depth + 1) for c in kids[agent_id]) if depth < 1000 else ""
        return f"<li>{label}{f'<ul>{sub}</ul>' if sub else ''}</li>"

    roots = [r.id for r in recs if r.parent_id is None or r.parent_id not in index]
    return f'<ul class="tree">{"".join(node(i, 0) for i in roots)}</ul>'


def _note(d: PageData) -> str:
    if d.pictures_note is None:
        return ""
    return (f'<p class="note" id="pictures-note"><b>Pictures and videos are left out.</b> '
            f"{_e(d.pictures_note)}. Then run <code>darlei report</code> again: figures and "
            "tables do not need them.</p>")


def page(d: PageData) -> str:
    """The complete index.html."""
    recs = d.run.records
    name = d.run.layout.run_dir.name
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>darlei report: {_e(name)}</title>
<style>{CSS}</style></head><body>
<h1>darlei run <code>{_e(name)}</code></h1>
{_note(d)}
<h2>Summary</h2>{_summary(d.run)}
<h2>Figures</h2>{_figures(d.figures)}
<h2>Generations</h2>{_generations(recs, d.ancestors)}
<h2>Best agents</h2>{_best(d)}
<h2>Mutation effects</h2>{_mutation_effects(d)}
<h2>Fitness measures</h2>{_measures(recs)}
<h2>Fitness noise</h2>{_noise(d)}
<h2>Evaluation tasks</h2>{_evaluation(d)}
<h2>Population brain</h2>{_brain(d.run)}
<h2>Failed and unfinished agents</h2>{_unfinished(recs)}
<h2>Family tree</h2><p>Initial agents at the left, each child under its parent
(fitness, or status when not done; then the mutation that made it).</p>{_tree(d)}
<h2>Config</h2><details><summary>config.yaml</summary><pre>{_e(cfg.dump_yaml(d.run.config))}</pre>
</details>
</body></html>
"""

"""A run's tables as markdown for the docs, from the records alone (a store or an exported table),
so the figures a page quotes are printed again by a command rather than copied by hand."""

from __future__ import annotations

from collections.abc import Sequence

from darlei import config as cfg
from darlei.analysis import frames, mutations, nulls
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain


def _f(x: float | None, digits: int = 3) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def generations(records: Sequence[AgentRecord], null: Sequence[nulls.AncestorBand]) -> str:
    """Per generation: agents, best and median fitness, surviving initial ancestors beside the
    random-parents range, distinct body plans and mean genome distance."""
    band = {b.generation: b for b in null}
    lines = ["| generation | agents | best | median | surviving initial ancestors | with random "
             "parents: median (95 %) | distinct body plans | mean genome distance |",
             "|---|---|---|---|---|---|---|---|"]
    for s in frames.generation_stats(records):
        b = band.get(s.generation)
        rand = f"{b.median:.0f} ({b.low:.0f}-{b.high:.0f})" if b is not None else "–"
        lines.append(f"| {s.generation} | {s.agents} | {_f(s.best)} | {_f(s.median)} | "
                     f"{s.surviving_ancestors} | {rand} | {s.topologies} | "
                     f"{_f(s.mean_distance, 2)} |")
    return "\n".join(lines)


def effects(rows: Sequence[mutations.Effect]) -> str:
    """Per operator: children, parents, mean ± clustered SE, median, share worse, and the
    neutral bands (bold: a mean outside its band)."""
    lines = ["| mutation | children | parents | mean child - parent ± SE (clustered) | median | "
             "worse | neutral: mean (95 %) | neutral: worse (95 %) |",
             "|---|---|---|---|---|---|---|---|"]
    for e in rows:
        mean = f"{e.mean:+.3f}" + (f" ± {e.se:.3f}" if e.se is not None else "")
        if e.band is not None and not e.band.holds(e.mean):
            mean = f"**{mean}**"
        band = f"{e.band.low:+.3f} to {e.band.high:+.3f}" if e.band is not None else "–"
        worse = (f"{100 * e.worse_band.low:.0f}-{100 * e.worse_band.high:.0f} %"
                 if e.worse_band is not None else "–")
        lines.append(f"| {e.operator} | {e.children} | {e.parents} | {mean} | {e.median:+.3f} | "
                     f"{100 * e.worse:.0f} % | {band} | {worse} |")
    return "\n".join(lines)


def run_tables(name: str, config: cfg.RunConfig, records: Sequence[AgentRecord],
               rows: Sequence[Retrain]) -> str:
    """The docs' tables of one run: generations beside random parents, mutation effects
    against the parents' run fitness and against their retrained mean."""
    ev = config.evolution
    null = nulls.random_parent_ancestors(records, ev.tournaments_per_generation, config.seed)
    m = mutations.analyse(records, rows, config)
    done = [r for r in records if r.status == "done"]
    parts = [f"Run `{name}` (seed {config.seed}, selection {ev.selection}, {len(records)} "
             f"agents, {len(done)} done, {sum(r.env_steps or 0 for r in done):,} env steps).",
             "**Per generation** (with random parents: the run's schedule replayed "
             f"{nulls.NULL_RUNS} times, each parent drawn uniformly from its aging window):"
             if null else "**Per generation** (no parents: no random-parents null):",
             generations(records, null)]
    if m.noise is not None:
        parts.append(f"Training noise: sd {m.noise.sd:.3f} per training, from "
                     f"{m.noise.bodies} bodies retrained twice or more.")
    if m.run_deltas:
        parts += ["**Mutation effects against the parent's fitness in the run** (the neutral "
                  "band simulates the tournaments that chose the parents):",
                  effects(m.against_run)]
    if m.retrained_deltas:
        parts += [f"**Against the parent's retrained mean** ({m.retrained_parents} parents "
                  "retrained):", effects(m.against_retrained)]
    return "\n\n".join(parts)

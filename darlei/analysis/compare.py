"""`darlei compare`: several runs side by side, per generation, on one self-contained page.

The tables here are pure functions of the runs' records and configs (so they can be checked on
stores built by hand); `build_comparison` writes the figures and OUT/index.html. Definitions
(also in docs/analysis.md):

- a run is labelled by its directory name (`name (2)`, `name (3)` ... when two share a name);
- config differences: every config field (dotted path) whose value is not the same in all runs;
- per generation, over the agents created in it: best and median fitness, surviving initial
  ancestors, distinct body plans and mean pairwise genome distance exactly as the run report
  computes them (`frames.generation_stats`); env steps: the sum of the `env_steps` its agents
  recorded (failed agents record none); wall time: from the first agent's `created_at` to the
  last `finished_at` among the agents of this and earlier generations (time a resumed run spent
  stopped counts: it is the wall clock a user waited);
- species (runs whose `evolution.selection` is `speciation`): the distinct species among a
  generation's done agents, as the strategy assigns them (`species_counter`);
- budget curve: done agents in completion order (`order`), env steps summed over them, and the
  best fitness among the agents done so far: the fair axis when runs spend different budgets;
- at equal env steps: each run's best fitness among the agents done within the fewest env steps
  any run has spent (`equal_steps`), so an unfinished run is set fairly against a finished one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from darlei.analysis import frames
from darlei.analysis.rundata import RunData
from darlei.config.compare import leaves
from darlei.errors import GenomeError
from darlei.morphology.genome import Genome
from darlei.store.records import AgentRecord

SpeciesCounter = Callable[[Sequence[AgentRecord]], int | None]
"""The number of species among the agents of one generation (None: none of them has one)."""


@dataclass(frozen=True)
class GenerationRow:
    """One generation of one run, as the comparison shows it."""

    stats: frames.GenerationStats
    """Fitness and diversity of the generation, as in the run report."""
    env_steps: int
    """Env steps its agents trained for."""
    cumulative_env_steps: int
    """Env steps of this and all earlier generations."""
    wall_s: float | None
    """Seconds from the run's first agent to the end of this generation's last agent."""
    species: int | None = None
    """Species among its agents (None: the run has no species)."""


@dataclass(frozen=True)
class BudgetPoint:
    """The run after one more agent finished training."""

    agent_id: str
    """The agent that finished."""
    env_steps: int
    """Env steps of every agent done so far (this one included)."""
    best: float
    """Best fitness among them."""


@dataclass(frozen=True)
class ComparedRun:
    """One run with everything the page shows about it."""

    label: str
    """Its name on the page: the directory name."""
    run: RunData
    """The run as read from its store."""
    rows: tuple[GenerationRow, ...]
    """One row per generation present, ascending."""
    curve: tuple[BudgetPoint, ...]
    """Best fitness against env steps spent, one point per done agent."""


def labels(runs: Sequence[RunData]) -> list[str]:
    """Directory names, with ' (2)', ' (3)' ... for a name seen before."""
    seen: dict[str, int] = {}
    out = []
    for run in runs:
        name = run.layout.run_dir.resolve().name or str(run.layout.run_dir)
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name} ({seen[name]})")
    return out


def config_differences(runs: Sequence[RunData]) -> list[tuple[str, tuple[Any, ...]]]:
    """(field path, the value in each run) of every field whose value differs between runs.

    Fields only some configs have (a newer darlei added them) count as differing, the missing
    values shown as None.
    """
    values = [dict(leaves(run.config)) for run in runs]
    paths: list[str] = []
    for v in values:
        paths += [p for p in v if p not in paths]
    out = []
    for path in paths:
        row = tuple(v.get(path) for v in values)
        if any(x != row[0] for x in row[1:]):
            out.append((path, row))
    return out


def selection_of(run: RunData) -> str:
    """The run's selection strategy (`evolution.selection`; configs older than that field ran
    the paper's aging tournament)."""
    return str(getattr(run.config.evolution, "selection", "aging_tournament"))


def species_counter(run: RunData) -> SpeciesCounter | None:
    """For a `speciation` run, the species count of a generation's done agents as the strategy
    assigns them (`darlei.morphology.species.assign_species`: every done agent with a readable
    genome, in completion order, joins the oldest species whose founder is closer than
    `evolution.speciation.threshold`); None for a run without species."""
    if selection_of(run) != "speciation":
        return None
    from darlei.morphology.species import assign_species  # pure: genomes and distances

    done = sorted((r for r in run.records if r.status == "done" and r.order is not None),
                  key=lambda r: r.order)
    genomes: list[tuple[str, Genome]] = []
    for r in done:
        try:
            genomes.append((r.id, Genome.from_json(r.genome_json)))
        except GenomeError:
            continue  # an unreadable genome was never selectable: it founds no species
    labels = assign_species([g for _, g in genomes], run.config.evolution.selection_options.threshold)
    species = dict(zip((i for i, _ in genomes), labels, strict=True))

    def count(members: Sequence[AgentRecord]) -> int | None:
        found = {species[r.id] for r in members if r.id in species}
        return len(found) if found else None

    return count


def _spent(records: Sequence[AgentRecord]) -> int:
    return sum(r.env_steps or 0 for r in records)


def generation_rows(records: Sequence[AgentRecord],
                    species: SpeciesCounter | None = None) -> list[GenerationRow]:
    """The per-generation table of one run (module docstring); species only with a counter."""
    groups: dict[int, list[AgentRecord]] = {}
    for r in records:
        groups.setdefault(r.generation, []).append(r)
    starts = [r.created_at for r in records if r.created_at is not None]
    start = min(starts) if starts else None
    rows, total, last_end = [], 0, None
    for stats in frames.generation_stats(records):
        members = groups[stats.generation]
        steps = _spent(members)
        total += steps
        ends = [r.finished_at for r in members if r.finished_at is not None]
        if ends:
            last_end = max(ends) if last_end is None else max(last_end, *ends)
        wall = None if start is None or last_end is None else max(0.0, last_end - start)
        rows.append(GenerationRow(stats=stats, env_steps=steps, cumulative_env_steps=total,
                                  wall_s=wall,
                                  species=None if species is None else species(members)))
    return rows


def budget_curve(records: Sequence[AgentRecord]) -> list[BudgetPoint]:
    """Best fitness so far against env steps spent so far, over done agents in completion
    order (agents done without a fitness add their steps but no point)."""
    done = sorted((r for r in records if r.status == "done" and r.order is not None),
                  key=lambda r: r.order)
    out, steps, best = [], 0, None
    for r in done:
        steps += r.env_steps or 0
        if r.fitness is not None:
            best = r.fitness if best is None else max(best, r.fitness)
        if best is not None:
            out.append(BudgetPoint(r.id, steps, best))
    return out


def equal_steps(curves: Sequence[Sequence[BudgetPoint]]) -> tuple[int | None, list[float | None]]:
    """(the fewest env steps any run has spent, each run's best fitness within them); (None,
    all None) when a run has no point yet."""
    if not curves or not all(curves):
        return None, [None] * len(curves)
    steps = min(c[-1].env_steps for c in curves)
    return steps, [max((p.best for p in c if p.env_steps <= steps), default=None)
                   for c in curves]


def compare_runs(runs: Sequence[RunData],
                 species: Callable[[RunData], SpeciesCounter | None] = species_counter,
                 ) -> list[ComparedRun]:
    """Every run's tables; `species(run)` gives the species counter of a run that has species."""
    return [ComparedRun(label, run, tuple(generation_rows(run.records, species(run))),
                        tuple(budget_curve(run.records)))
            for label, run in zip(labels(runs), runs, strict=True)]


def wall_time(run: ComparedRun) -> float | None:
    """The run's wall time: that of its last generation."""
    return run.rows[-1].wall_s if run.rows else None

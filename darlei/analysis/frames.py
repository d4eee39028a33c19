"""Pure tables over a population: lineages, mutation cycles, improvements, per-generation stats.

Everything here takes a list of `AgentRecord` (any mix of done, failed, pending and running
agents, in any order) and returns plain values, so every figure can be checked on a population
built by hand. Definitions (also in docs/analysis.md):

- initial ancestor of an agent: follow `parent_id` until an agent with no parent (or whose parent
  is not in the population); that agent is the initial ancestor (an initial agent is its own);
- mutation cycles: the number of `parent_id` steps from the agent to its initial ancestor;
- improvement: 100 x (fitness - ancestor fitness) / |ancestor fitness|, for done agents whose
  initial ancestor is done with a non-zero fitness (None otherwise);
- surviving initial ancestors of generation g: the number of distinct initial ancestors among the
  agents created in generation g (failed ones included: they were still bred from that line);
- mutation effect of a child: its fitness minus its parent's, for done children whose parent is
  in the population and done (the paper's finding: the average mutation is harmful;
  `darlei.analysis.mutations` computes it, against the parent's retrainings too);
- parents: the done agents with at least one done child, and how many (the bodies whose
  retraining turns child minus parent into child minus the parent's unselected fitness);
- distinct lineages: the initial ancestors' lines (an initial agent and all its descendants;
  for random search every agent is a line of its own); while fewer than k lines hold a done
  agent, the line whose root was created first is split into its root alone and its
  children's lines. The best agent of each of the k lines whose best is fittest are the
  "best of the k most distinct lineages": any two of them have their most recent common
  ancestor as early as the family tree allows, so they are k evolutionary outcomes, not one.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from darlei.analysis.genomes import GenomeDescriptor, describe, mean_pairwise_distance
from darlei.errors import RunError
from darlei.store.records import AgentRecord, lineage_of


def by_id(records: Iterable[AgentRecord]) -> dict[str, AgentRecord]:
    """The records keyed by id; RunError on a duplicate id."""
    out: dict[str, AgentRecord] = {}
    for r in records:
        if r.id in out:
            raise RunError(f"agent id {r.id!r} appears twice in the population")
        out[r.id] = r
    return out


def lineage(records: Sequence[AgentRecord], agent_id: str) -> list[str]:
    """Ids from the initial ancestor down to `agent_id` (inclusive); RunError on a cycle."""
    index = by_id(records)
    return lineage_of(index, agent_id)


def lineages(records: Sequence[AgentRecord]) -> dict[str, list[str]]:
    """The lineage (initial ancestor first) of every agent."""
    index = by_id(records)
    return {i: lineage_of(index, i) for i in index}


def initial_ancestors(records: Sequence[AgentRecord]) -> dict[str, str]:
    """The initial ancestor of every agent (an initial agent maps to itself)."""
    return {i: chain[0] for i, chain in lineages(records).items()}


def mutation_cycles(records: Sequence[AgentRecord]) -> dict[str, int]:
    """The number of mutations between every agent and its initial ancestor."""
    return {i: len(chain) - 1 for i, chain in lineages(records).items()}


def improvements(records: Sequence[AgentRecord]) -> dict[str, float | None]:
    """Percentage improvement of each agent's fitness over its initial ancestor's (see module)."""
    index = by_id(records)
    roots = initial_ancestors(records)
    out: dict[str, float | None] = {}
    for i, r in index.items():
        root = index[roots[i]]
        if r.status != "done" or root.status != "done" or r.fitness is None \
                or root.fitness is None or root.fitness == 0:
            out[i] = None
        else:
            out[i] = 100.0 * (r.fitness - root.fitness) / abs(root.fitness)
    return out


def agents_per_cycle(records: Sequence[AgentRecord],
                     statuses: tuple[str, ...] = ("done",)) -> dict[int, int]:
    """Agents with a status in `statuses` at each mutation-cycle count (ascending keys)."""
    cycles = mutation_cycles(records)
    counts = Counter(cycles[r.id] for r in records if r.status in statuses)
    return dict(sorted(counts.items()))


@dataclass(frozen=True)
class CyclePoint:
    """One done agent placed on the three-panel figure."""

    id: str
    """Agent id."""
    cycles: int
    """Mutations from its initial ancestor."""
    fitness: float
    """Its fitness."""
    improvement: float | None
    """Percent improvement over its initial ancestor (None if undefined)."""


def cycle_points(records: Sequence[AgentRecord]) -> list[CyclePoint]:
    """Every done agent with a fitness, with its cycle count and improvement."""
    cycles = mutation_cycles(records)
    imp = improvements(records)
    return [CyclePoint(r.id, cycles[r.id], r.fitness, imp[r.id]) for r in records
            if r.status == "done" and r.fitness is not None]


@dataclass(frozen=True)
class GenerationStats:
    """Summary of the agents created in one generation."""

    generation: int
    """Generation number (0: the initial population)."""
    agents: int
    """Agents created in it (any status)."""
    done: int
    """Agents that finished training."""
    failed: int
    """Agents that failed."""
    best: float | None
    """Highest fitness among its done agents."""
    median: float | None
    """Median fitness among its done agents."""
    surviving_ancestors: int
    """Distinct initial ancestors among its agents (the diversity-collapse measure)."""
    topologies: int
    """Distinct body topologies among its agents (genomes that could be read)."""
    mean_distance: float | None
    """Mean pairwise genome distance among its agents (None with fewer than 2 readable)."""


def generation_stats(records: Sequence[AgentRecord],
                     descriptor: Callable[[str], GenomeDescriptor | None] = describe,
                     ) -> list[GenerationStats]:
    """One row per generation present in the population, ascending."""
    roots = initial_ancestors(records)
    groups: dict[int, list[AgentRecord]] = {}
    for r in records:
        groups.setdefault(r.generation, []).append(r)
    rows = []
    for g in sorted(groups):
        members = groups[g]
        fits = [r.fitness for r in members if r.status == "done" and r.fitness is not None]
        descs = [d for d in (descriptor(r.genome_json) for r in members) if d is not None]
        rows.append(GenerationStats(
            generation=g,
            agents=len(members),
            done=sum(r.status == "done" for r in members),
            failed=sum(r.status == "failed" for r in members),
            best=max(fits) if fits else None,
            median=statistics.median(fits) if fits else None,
            surviving_ancestors=len({roots[r.id] for r in members}),
            topologies=len({d.topology for d in descs}),
            mean_distance=mean_pairwise_distance(descs),
        ))
    return rows


def best_agents(records: Sequence[AgentRecord], k: int) -> list[AgentRecord]:
    """The k done agents of highest fitness (ties broken by creation order)."""
    done = [r for r in records if r.status == "done" and r.fitness is not None]
    return sorted(done, key=lambda r: (-r.fitness, r.created))[:k]


def children(records: Sequence[AgentRecord]) -> dict[str, list[str]]:
    """Each agent's children ids in creation order (agents without children map to [])."""
    out: dict[str, list[str]] = {r.id: [] for r in records}
    for r in sorted(records, key=lambda r: r.created):
        if r.parent_id is not None and r.parent_id in out:
            out[r.parent_id].append(r.id)
    return out


def parents(records: Sequence[AgentRecord]) -> dict[str, int]:
    """Each done agent with done children -> how many (see module), most children first, ties
    by creation order."""
    index = by_id(records)
    counts: Counter[str] = Counter()
    for r in records:
        parent = index.get(r.parent_id) if r.parent_id is not None else None
        if (parent is not None and r.status == "done" and r.fitness is not None
                and parent.status == "done" and parent.fitness is not None):
            counts[parent.id] += 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], index[kv[0]].created)))


def distinct_lineage_bests(records: Sequence[AgentRecord], k: int) -> list[AgentRecord]:
    """The best agent of each of the k most distinct lineages (see module), fittest first."""
    index = by_id(records)
    kids = children(records)
    done = {r.id for r in records if r.status == "done" and r.fitness is not None}

    def subtree(root: str) -> list[str]:
        out, stack = [], [root]
        while stack:
            i = stack.pop()
            out.append(i)
            stack.extend(kids[i])
        return out

    roots = [r.id for r in sorted(records, key=lambda r: r.created)
             if r.parent_id is None or r.parent_id not in index]
    lines: list[tuple[str, bool]] = [(root, True) for root in roots]  # (root, whole subtree?)

    def members(line: tuple[str, bool]) -> list[str]:
        return subtree(line[0]) if line[1] else [line[0]]

    while sum(any(i in done for i in members(line)) for line in lines) < k:
        splittable = [line for line in lines if line[1] and kids[line[0]]]
        if not splittable:
            break
        oldest = min(splittable, key=lambda line: index[line[0]].created)
        at = lines.index(oldest)
        lines[at:at + 1] = [(oldest[0], False), *((c, True) for c in kids[oldest[0]])]
    bests = []
    for line in lines:
        scored = [index[i] for i in members(line) if i in done]
        if scored:
            bests.append(best_agents(scored, 1)[0])
    return sorted(bests, key=lambda r: (-r.fitness, r.created))[:k]  # type: ignore[operator]


MEASURES = ("fitness", "mean_reward", "mean_return", "forward_speed", "eval_return",
            "eval_speed")
"""The per-agent measures a training records (train.fitness picks which one is `fitness`)."""


def measure_agreement(records: Sequence[AgentRecord]
                      ) -> tuple[tuple[str, ...], list[list[float | None]], int]:
    """(measures present, their Spearman rank correlations, agents compared) over the done
    agents: how far choosing by one measure would choose the same bodies as by another."""
    done = [r for r in records if r.status == "done"]
    cols = {m: [r.fitness if m == "fitness" else r.measured(m) for r in done] for m in MEASURES}
    present = tuple(m for m, v in cols.items()
                    if len(v) >= 3 and all(x is not None and math.isfinite(x) for x in v)
                    and len(set(v)) > 1)
    if "mean_reward" in present and cols["mean_reward"] == cols["fitness"]:
        present = tuple(m for m in present if m != "mean_reward")  # the same numbers twice
    ranks = {m: _ranks(cols[m]) for m in present}
    matrix = [[_pearson(ranks[a], ranks[b]) for b in present] for a in present]
    return present, matrix, len(done)


def _ranks(values: Sequence[float]) -> list[float]:
    """Ranks 0..n-1, ties given their mean rank."""
    order = sorted(range(len(values)), key=lambda i: values[i])
    ranks = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2
        i = j + 1
    return ranks


def _pearson(a: Sequence[float], b: Sequence[float]) -> float | None:
    ma, mb = statistics.fmean(a), statistics.fmean(b)
    num = sum((x - ma) * (y - mb) for x, y in zip(a, b, strict=True))
    den = math.sqrt(sum((x - ma) ** 2 for x in a) * sum((y - mb) ** 2 for y in b))
    return num / den if den > 0 else None

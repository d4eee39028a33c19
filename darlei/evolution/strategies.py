"""Parent-selection strategies behind one interface: `choose_parent(pool, rng, config)`; each is
registered in `darlei.registry.SELECTIONS` with its config dataclass (`evolution.<name>.<knob>`).

Each strategy is a pure function of the pool (the aging window's records and the older finished
agents, with their genomes and behaviour descriptors as stored), the keyed random stream the
engine passes (`rng(seed, "tournament", k)` for child k) and the evolution config. Nothing is
kept between calls: species, niches and the novelty archive are rebuilt from the records every
time, so a run killed and resumed makes the same decisions, and several workers stay
asynchronous. `evolution.selection` names the strategy (docs/evolution.md):

- `aging_tournament`: the paper's tournament, `selection.tournament`, unchanged.
- `fitness_sharing`: tournament on shifted fitness / niche count.
- `speciation`: a species chosen in proportion to its mean shifted fitness, then a tournament
  within it.
- `novelty`: tournament on (1 - w) rank(fitness) + w rank(novelty).
- `random_search`: no parent at all; every child is a fresh random creature (fresh=True), the
  baseline an evolution must beat at equal env steps.

Fitness may be negative, and dividing a negative number by a niche count would reward
crowding, so sharing and speciation use the shifted fitness f - min(f over the window) >= 0.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from darlei.config import EvolutionConfig, MorphologyConfig
from darlei.config.checks import Checks
from darlei.contracts.behaviour import parse_descriptor
from darlei.errors import GenomeError
from darlei.evolution import selection
from darlei.morphology.distance import genome_distance
from darlei.morphology.genome import Genome
from darlei.morphology.species import assign_species
from darlei.registry import SELECTIONS, Entry
from darlei.seeding import rng as seeded_rng
from darlei.store.records import AgentRecord


class UnreadableGenome(GenomeError):
    """A window agent's stored genome cannot be parsed; the engine fails that agent."""

    def __init__(self, agent_id: str, error: GenomeError) -> None:
        super().__init__(f"stored genome unreadable: {error}")
        self.agent_id = agent_id


@dataclass(frozen=True)
class Pool:
    """What a strategy sees: the selectable window and the done agents older than it."""

    window: tuple[AgentRecord, ...]
    """Agents selectable now (selection.window), in completion order."""
    older: tuple[AgentRecord, ...] = ()
    """Done agents that aged out of the window (selection.older), oldest first."""


Strategy = Callable[[Pool, np.random.Generator, EvolutionConfig], AgentRecord]


def choose_parent(pool: Pool, rng: np.random.Generator, ev: EvolutionConfig) -> AgentRecord:
    """The parent of the next child under `ev.selection` (its entry in SELECTIONS)."""
    if not pool.window:
        raise ValueError("cannot choose a parent from an empty window")
    entry = SELECTIONS.get(ev.selection)
    if entry.info.get("fresh"):
        raise ValueError(f"{ev.selection} makes children without parents")
    return entry.build(pool, rng, ev)


@dataclass(frozen=True)
class SharingConfig:
    """fitness_sharing's knobs (`evolution.fitness_sharing.<knob>`)."""

    radius: float = 3.0
    """Genomes closer than this (genome distance) share a niche."""

    def __post_init__(self) -> None:
        Checks(self, "evolution.fitness_sharing").positive("radius")


@dataclass(frozen=True)
class SpeciationConfig:
    """speciation's knobs (`evolution.speciation.<knob>`)."""

    threshold: float = 3.0
    """An agent joins the oldest species whose founder is closer than this."""
    min_size: int = 2
    """Species with fewer members in the window are not chosen (unless none has that many)."""

    def __post_init__(self) -> None:
        c = Checks(self, "evolution.speciation")
        c.positive("threshold")
        c.at_least(1, "min_size")
        c.at_most(100_000, "min_size")


@dataclass(frozen=True)
class NoveltyConfig:
    """novelty's knobs (`evolution.novelty.<knob>`)."""

    weight: float = 0.5
    """w in score = (1 - w) rank(fitness) + w rank(novelty)."""
    k: int = 5
    """Nearest neighbours (window plus archive) averaged for an agent's novelty."""

    def __post_init__(self) -> None:
        c = Checks(self, "evolution.novelty")
        c.within(0.0, 1.0, "weight")
        c.at_least(1, "k")
        c.at_most(100_000, "k")


@SELECTIONS.register("aging_tournament", "the paper's: the fittest of `participants` agents "
                     "drawn from the aging window")
def aging_tournament(pool: Pool, rng: np.random.Generator, ev: EvolutionConfig) -> AgentRecord:
    """The paper's: the fittest of `participants` agents drawn uniformly from the window."""
    return selection.tournament(pool.window, rng, ev.participants)


# -- genomes and fitness ---------------------------------------------------------------------

@lru_cache(maxsize=4096)
def _parse(text: str) -> Genome:
    return Genome.from_json(text)


def genome_of(record: AgentRecord) -> Genome:
    """The record's genome (parsed once per text); UnreadableGenome if it cannot be."""
    try:
        return _parse(record.genome_json)
    except GenomeError as e:
        raise UnreadableGenome(record.id, e) from None


def fitness_of(record: AgentRecord) -> float:
    """The selection fitness; -inf when missing or not finite (never chosen over a number)."""
    f = record.fitness
    return float(f) if f is not None and math.isfinite(f) else float("-inf")


def shifted_fitness(records: Sequence[AgentRecord]) -> list[float]:
    """f - min(f) over `records` (>= 0); a missing fitness counts as the minimum."""
    values = [fitness_of(r) for r in records]
    finite = [v for v in values if math.isfinite(v)]
    low = min(finite) if finite else 0.0
    return [v - low if math.isfinite(v) else 0.0 for v in values]


def _best(drawn: Sequence[int], score: Sequence[float]) -> int:
    """The drawn index with the highest score; ties go to the first drawn."""
    best = drawn[0]
    for i in drawn[1:]:
        if score[i] > score[best]:
            best = i
    return best


def _draw_indices(n: int, rng: np.random.Generator, participants: int) -> list[int]:
    """Tournament participants as window indices, drawn exactly as `selection.draw` draws."""
    if participants < 1:
        raise ValueError(f"a tournament needs >= 1 participant, got {participants}")
    return [int(i) for i in rng.integers(0, n, size=participants)]


# -- fitness sharing --------------------------------------------------------------------------

def sharing(d: float, radius: float) -> float:
    """The triangular sharing function: 1 - d / radius inside the radius, 0 outside."""
    return 1.0 - d / radius if d < radius else 0.0


def niche_counts(genomes: Sequence[Genome], radius: float,
                 among: Sequence[int] | None = None) -> list[float]:
    """m_i = sum over j of sharing(distance(i, j)), j over all genomes (i itself gives 1), for
    the indices `among` (default: all)."""
    idx = range(len(genomes)) if among is None else among
    return [sum(sharing(genome_distance(genomes[i], g), radius) for g in genomes) for i in idx]


@SELECTIONS.register("fitness_sharing", "tournament on shifted fitness divided by the niche "
                     "count within a genome distance", SharingConfig)
def fitness_sharing(pool: Pool, rng: np.random.Generator, ev: EvolutionConfig) -> AgentRecord:
    """Tournament on shifted fitness divided by the niche count within `radius`."""
    win = pool.window
    genomes = [genome_of(r) for r in win]
    drawn = _draw_indices(len(win), rng, ev.participants)
    shifted = shifted_fitness(win)
    unique = sorted(set(drawn))
    niches = dict(zip(unique, niche_counts(genomes, ev.selection_options.radius, unique), strict=True))
    score = [shifted[i] / niches[i] if i in niches else 0.0 for i in range(len(win))]
    return win[_best(drawn, score)]


# -- speciation -------------------------------------------------------------------------------

def species_of_window(pool: Pool, threshold: float) -> list[list[int]]:
    """The window's species as lists of window indices, in founding order (empty ones left
    out); the older agents are replayed first so species persist across generations."""
    older = []
    for r in pool.older:
        try:
            older.append(genome_of(r))
        except UnreadableGenome:
            continue  # no longer selectable; its species keeps its other members
    labels = assign_species(older + [genome_of(r) for r in pool.window], threshold)
    groups: dict[int, list[int]] = {}
    for i, s in enumerate(labels[len(older):]):
        groups.setdefault(s, []).append(i)
    return [groups[s] for s in sorted(groups)]


@SELECTIONS.register("speciation", "a species drawn by its mean shifted fitness, then a "
                     "tournament within it", SpeciationConfig)
def speciation(pool: Pool, rng: np.random.Generator, ev: EvolutionConfig) -> AgentRecord:
    """A species drawn with probability proportional to its mean shifted fitness (the sum of
    its members' adjusted fitness f / |S|), among species with at least `min_size`
    members in the window (all species when none has that many), then a tournament in it."""
    win, opts = pool.window, ev.selection_options
    species = species_of_window(pool, opts.threshold)
    eligible = [s for s in species if len(s) >= opts.min_size] or species
    shifted = shifted_fitness(win)
    weights = np.array([sum(shifted[i] for i in s) / len(s) for s in eligible])
    total = float(weights.sum())
    p = weights / total if total > 0 else np.full(len(eligible), 1.0 / len(eligible))
    chosen = eligible[min(int(np.searchsorted(np.cumsum(p), rng.random(), side="right")),
                          len(eligible) - 1)]
    return selection.tournament([win[i] for i in chosen], rng, ev.participants)


# -- novelty ----------------------------------------------------------------------------------

def ranks(values: Sequence[float]) -> list[float]:
    """Ranks scaled to [0, 1] (0 the lowest), ties sharing their mean rank; 0 for one value."""
    n = len(values)
    if n <= 1:
        return [0.0] * n
    order = sorted(range(n), key=lambda i: values[i])
    out = [0.0] * n
    start = 0
    while start < n:
        end = start
        while end + 1 < n and values[order[end + 1]] == values[order[start]]:
            end += 1
        for j in range(start, end + 1):
            out[order[j]] = (start + end) / 2 / (n - 1)
        start = end + 1
    return out


def novelty_scores(window_desc: Sequence[tuple[float, ...] | None],
                   archive_desc: Sequence[tuple[float, ...]], k: int) -> list[float]:
    """Mean distance of each window descriptor to its k nearest others among window and
    archive, after scaling each dimension by its standard deviation over them (so a metre of
    displacement does not outweigh every contact frequency); -inf for a missing descriptor."""
    known = [d for d in window_desc if d is not None] + list(archive_desc)
    if not known:
        return [float("-inf")] * len(window_desc)
    x = np.asarray(known, dtype=np.float64)
    std = x.std(0)
    x = (x - x.mean(0)) / np.where(std > 0, std, 1.0)
    dist = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    out, row = [], 0
    for d in window_desc:
        if d is None:
            out.append(float("-inf"))
            continue
        others = np.delete(dist[row], row)
        row += 1
        out.append(float(np.sort(others)[:k].mean()) if others.size else 0.0)
    return out


@SELECTIONS.register("novelty", "tournament on a mix of fitness rank and behaviour novelty "
                     "rank", NoveltyConfig)
def novelty(pool: Pool, rng: np.random.Generator, ev: EvolutionConfig) -> AgentRecord:
    """Tournament on (1 - w) rank(fitness) + w rank(novelty); the archive is every done agent
    older than the window that has a descriptor."""
    win = pool.window
    desc = [parse_descriptor(r.measured("behaviour")) for r in win]
    archive = [d for d in (parse_descriptor(r.measured("behaviour")) for r in pool.older)
               if d is not None]
    nov = novelty_scores(desc, archive, ev.selection_options.k)
    rf, rn = ranks([fitness_of(r) for r in win]), ranks(nov)
    w = ev.selection_options.weight
    score = [(1.0 - w) * a + w * b for a, b in zip(rf, rn, strict=True)]
    drawn = _draw_indices(len(win), rng, ev.participants)
    return win[_best(drawn, score)]



# -- random search ----------------------------------------------------------------------------

RANDOM_MUTATION = "random"
"""The mutation name of a random_search child: a body drawn afresh, not mutated from a parent."""

FreshChild = Callable[[MorphologyConfig, int, int, str], Genome]
"""(morphology, run seed, child index, child id) -> the child's genome, with no parent."""


def random_search(morphology: MorphologyConfig, seed: int, index: int, child_id: str) -> Genome:
    """A fresh valid random creature, grown as the initial population's candidates are
    (`sample_genome`) but from a stream of its own, `rng(seed, "random_search", index)`, so a
    resumed run draws the same child k; GenomeError if no valid body grows."""
    from darlei.morphology.sample import sample_genome

    genome = sample_genome(morphology, seeded_rng(seed, "random_search", index), child_id)
    return dataclasses.replace(genome, mutation=RANDOM_MUTATION)


SELECTIONS.add(Entry("random_search", random_search, "the baseline without parents: every "
                     "child a fresh random creature", info={"fresh": True}))
"""A strategy whose entry's info says fresh=True makes parentless children: its build is a
FreshChild, and the engine asks it before it draws a tournament."""

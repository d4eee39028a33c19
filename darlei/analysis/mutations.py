"""Mutation effects measured without the tournament's bias, and the band neutral mutations give.

Child minus parent, as the paper takes it (`run_deltas`), compares the child's one training
with the parent's one training; but a parent is a tournament winner, and a winner's one
training is luckier than its body (selected upward), so even a neutral mutation looks harmful.
Two ways out, both computed here from the store's records and retrainings:

- against the retrained parent: child minus the mean of the parent's `darlei noise`
  retrainings (fresh seeds, unselected; `retrains.fresh`), per operator, with the standard error
  clustered by parent (children of one parent share its retrained mean, so they are not
  independent): var = G / (G - 1) x sum over parents of (sum of their children's residuals)^2
  / n^2, G parents, n children;
- the neutral band: the same statistic where every mutation is neutral (the child's true
  fitness is its parent's) and only training luck acts. The luck is the run's own: the
  within-body deviations of the retrainings (each body's trainings minus their mean, scaled by
  sqrt(m / (m - 1)), both signs), drawn with replacement. Per simulated run:
  - against the retrained parent: child's luck minus the mean of as many draws as the parent
    has retrainings, one set per parent (the clustering kept);
  - against the parent's run fitness: every done agent gets one training's luck on top of
    its true fitness (the landscape the tournaments saw); each child's tournament is drawn
    again from its own aging window (`nulls.windows`, `evolution.participants` with
    replacement) and won on those fitnesses, and the child scores its winner's fitness plus
    fresh luck: child minus parent is then the child's luck minus the winner's, which the
    tournament selected. Only for the aging tournament (other strategies choose otherwise).
  The true fitness of a body is its retrained mean where it has one (the parents), else its
  fitness in the run (which carries one training's luck too: where a window holds near-clones
  that never were retrained, the simulated selection picks less luck than the real one did, so
  the band is a little short of the bias). The band is the central 95 % of `runs` simulated runs (`rng(run seed, "neutral-...")`) for
  each operator's mean and share worse. A mean outside it is an effect beyond luck and
  selection.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from darlei import config as cfg
from darlei.analysis import frames, nulls
from darlei.seeding import rng
from darlei.store import retrains as retrains_table
from darlei.store.records import AgentRecord
from darlei.store.retrains import Retrain

NEUTRAL_RUNS = 500
"""Simulated runs of the neutral band."""


@dataclass(frozen=True)
class Noise:
    """A run's training luck, from its retrainings."""

    deviations: tuple[float, ...]
    """Within-body deviations (both signs), each with the variance of one training."""
    bodies: int
    """Bodies with two or more fresh retrainings, whose deviations these are."""

    @property
    def sd(self) -> float:
        return float(np.sqrt(np.mean(np.square(self.deviations))))


def training_noise(rows: Sequence[Retrain], run_seed: int) -> Noise | None:
    """The luck of one training (see module); None with no body retrained twice or more."""
    by: dict[str, list[float]] = {}
    for r in retrains_table.fresh(list(rows), run_seed):
        by.setdefault(r.agent_id, []).append(float(r.fitness))  # type: ignore[arg-type]
    devs: list[float] = []
    bodies = 0
    for fs in by.values():
        if len(fs) >= 2:
            bodies += 1
            m, scale = statistics.fmean(fs), math.sqrt(len(fs) / (len(fs) - 1))
            devs += [s * (f - m) * scale for f in fs for s in (1, -1)]
    return Noise(tuple(devs), bodies) if devs else None


@dataclass(frozen=True)
class Band:
    """The central 95 % of a statistic over the neutral simulated runs."""

    low: float
    high: float

    def holds(self, x: float) -> bool:
        return self.low <= x <= self.high


@dataclass(frozen=True)
class Effect:
    """One operator's children (or "all") against their parents."""

    operator: str
    children: int
    parents: int
    """Distinct parents of those children."""
    mean: float
    """Mean of child minus parent."""
    se: float | None
    """Its standard error, clustered by parent (None with one parent)."""
    median: float
    worse: float
    """Share of the children below their parent (0 to 1)."""
    band: Band | None = None
    """Where `mean` falls if every mutation is neutral (None: no noise measured)."""
    worse_band: Band | None = None
    """Where `worse` falls then."""


@dataclass(frozen=True)
class Delta:
    """One child against its parent (the operator that made it, both ids, the difference)."""

    operator: str
    parent: str
    child: str
    value: float


def run_deltas(records: Sequence[AgentRecord]) -> list[Delta]:
    """Child minus the parent's run fitness, for every done child whose parent is in the
    population and done (in creation order)."""
    index = frames.by_id(records)
    return [Delta(r.mutation or "unknown", r.parent_id, r.id,  # type: ignore[arg-type]
                  r.fitness - index[r.parent_id].fitness)  # type: ignore[operator]
            for r in sorted(records, key=lambda r: r.created)
            if r.parent_id in index and r.status == "done" and r.fitness is not None
            and index[r.parent_id].status == "done" and index[r.parent_id].fitness is not None]


def parent_means(rows: Sequence[Retrain], run_seed: int) -> dict[str, list[float]]:
    """Each retrained agent -> its fresh retrainings' fitness."""
    out: dict[str, list[float]] = {}
    for r in retrains_table.fresh(list(rows), run_seed):
        out.setdefault(r.agent_id, []).append(float(r.fitness))  # type: ignore[arg-type]
    return out


def retrained_deltas(records: Sequence[AgentRecord], rows: Sequence[Retrain],
                     run_seed: int) -> list[Delta]:
    """Child minus the mean of its parent's fresh retrainings, for the children whose parent
    has any."""
    fits = parent_means(rows, run_seed)
    index = frames.by_id(records)
    return [Delta(d.operator, d.parent, d.child,
                  index[d.child].fitness - statistics.fmean(fits[d.parent]))  # type: ignore[operator]
            for d in run_deltas(records) if d.parent in fits]


def clustered_se(deltas: Sequence[Delta]) -> float | None:
    """Standard error of the mean of `deltas`, clustered by parent (see module)."""
    groups = {d.parent for d in deltas}
    if len(groups) < 2:
        return None
    m = statistics.fmean(d.value for d in deltas)
    sums: dict[str, float] = {}
    for d in deltas:
        sums[d.parent] = sums.get(d.parent, 0.0) + d.value - m
    g, n = len(groups), len(deltas)
    return math.sqrt(g / (g - 1) * sum(s * s for s in sums.values()) / (n * n))


def _by_operator(deltas: Sequence[Delta]) -> list[tuple[str, list[Delta]]]:
    groups: dict[str, list[Delta]] = {}
    for d in deltas:
        groups.setdefault(d.operator, []).append(d)
    rows = [(op, groups[op]) for op in sorted(groups)]
    return rows + [("all", list(deltas))] if deltas else rows


def effects(deltas: Sequence[Delta], bands: dict[str, tuple[Band, Band]] | None = None
            ) -> list[Effect]:
    """One row per operator, then "all"."""
    bands = bands or {}
    out = []
    for op, ds in _by_operator(deltas):
        vals = [d.value for d in ds]
        band, worse_band = bands.get(op, (None, None))
        out.append(Effect(op, len(ds), len({d.parent for d in ds}), statistics.fmean(vals),
                          clustered_se(ds), statistics.median(vals),
                          sum(v < 0 for v in vals) / len(vals), band, worse_band))
    return out


def _bands(deltas: Sequence[Delta], sims: np.ndarray) -> dict[str, tuple[Band, Band]]:
    """Per operator, the bands of the mean and share worse of `sims` (runs x deltas)."""
    out = {}
    for op, _ in _by_operator(deltas):
        cols = [i for i, d in enumerate(deltas) if op == "all" or d.operator == op]
        means = sims[:, cols].mean(axis=1)
        worse = (sims[:, cols] < 0).mean(axis=1)
        out[op] = (Band(*np.percentile(means, [2.5, 97.5]).tolist()),
                   Band(*np.percentile(worse, [2.5, 97.5]).tolist()))
    return out


def retrained_band(deltas: Sequence[Delta], rows: Sequence[Retrain], run_seed: int,
                   noise: Noise, runs: int = NEUTRAL_RUNS) -> dict[str, tuple[Band, Band]]:
    """The neutral bands of child minus retrained parent (see module)."""
    gen = rng(run_seed, "neutral-retrained")
    dev = np.array(noise.deviations)
    counts = {p: len(f) for p, f in parent_means(rows, run_seed).items()}
    parents = sorted({d.parent for d in deltas})
    at = {p: i for i, p in enumerate(parents)}
    luck = np.zeros((runs, len(parents)))
    for i, p in enumerate(parents):
        luck[:, i] = gen.choice(dev, size=(runs, counts[p])).mean(axis=1)
    child = gen.choice(dev, size=(runs, len(deltas)))
    sims = child - luck[:, [at[d.parent] for d in deltas]]
    return _bands(deltas, sims)


def selected_band(records: Sequence[AgentRecord], rows: Sequence[Retrain],
                  deltas: Sequence[Delta], evolution: cfg.EvolutionConfig, run_seed: int,
                  noise: Noise, runs: int = NEUTRAL_RUNS) -> dict[str, tuple[Band, Band]] | None:
    """The neutral bands of child minus the parent's run fitness, its tournaments simulated
    (see module); None for a strategy other than the aging tournament or a child without a
    window."""
    if evolution.selection != "aging_tournament" or not deltas:
        return None
    wins = nulls.windows(records, evolution.tournaments_per_generation)
    done = [r for r in records if r.status == "done" and r.fitness is not None]
    at = {r.id: i for i, r in enumerate(done)}
    if any(not wins.get(d.child) for d in deltas):
        return None
    gen = rng(run_seed, "neutral-selected")
    dev = np.array(noise.deviations)
    retrained = {a: statistics.fmean(f) for a, f in parent_means(rows, run_seed).items()}
    true = np.array([retrained.get(r.id, r.fitness) for r in done])
    luck = gen.choice(dev, size=(runs, len(done)))  # each agent's one training
    seen = true + luck
    rows = np.arange(runs)[:, None]
    sims = np.empty((runs, len(deltas)))
    for k, d in enumerate(deltas):
        window = np.array([at[i] for i in wins[d.child]])
        drawn = window[gen.integers(0, len(window), size=(runs, evolution.participants))]
        first = np.argmax(seen[rows, drawn], axis=1)  # ties: the first drawn, as the engine
        winner = drawn[np.arange(runs), first]
        sims[:, k] = gen.choice(dev, size=runs) - luck[np.arange(runs), winner]
    return _bands(deltas, sims)


@dataclass(frozen=True)
class MutationAnalysis:
    """Everything the report shows about mutation effects."""

    against_run: list[Effect]
    """Child minus the parent's run fitness (with the selection-simulated band, if noise)."""
    against_retrained: list[Effect]
    """Child minus the parent's retrained mean (empty without retrained parents)."""
    run_deltas: list[Delta]
    retrained_deltas: list[Delta]
    noise: Noise | None
    retrained_parents: int
    """Parents of scored children that have fresh retrainings."""


def analyse(records: Sequence[AgentRecord], rows: Sequence[Retrain],
            config: cfg.RunConfig, runs: int = NEUTRAL_RUNS) -> MutationAnalysis:
    """Both comparisons with their neutral bands (bands only where noise was measured)."""
    seed = config.seed
    naive = run_deltas(records)
    fair = retrained_deltas(records, rows, seed)
    noise = training_noise(rows, seed)
    naive_bands = fair_bands = None
    if noise is not None:
        naive_bands = selected_band(records, rows, naive, config.evolution, seed, noise, runs)
        if fair:
            fair_bands = retrained_band(fair, rows, seed, noise, runs)
    return MutationAnalysis(effects(naive, naive_bands), effects(fair, fair_bands), naive, fair,
                            noise, len({d.parent for d in fair}))

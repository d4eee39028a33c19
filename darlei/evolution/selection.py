"""Tournament selection over an aging window, as pure functions of the population's records.

DARLEI computes the generation G = floor((Q - P) / T) from the Q agents
finished so far and draws the tournament from the window [T*G, Q) of finished agents in order
of completion, so the oldest T*G agents can no longer become parents. Here "finished" means
trained successfully: an agent's age is its completion order (`AgentRecord.order`, assigned by
the store in the transaction that records its result), never a file time, and a failed agent
is never in the window. Nothing here touches the store, the clock or a global RNG.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from darlei.config import EvolutionConfig
from darlei.store.records import AgentRecord


def generation(finished: int, population: int, per_generation: int) -> int:
    """G = floor((Q - P) / T) for Q finished agents (0 while the initial population trains)."""
    if population < 1 or per_generation < 1:
        raise ValueError(f"population and tournaments per generation must be >= 1, got "
                         f"{population} and {per_generation}")
    if finished < 0:
        raise ValueError(f"finished count must be >= 0, got {finished}")
    return max(0, (finished - population) // per_generation)


def total_agents(cfg: EvolutionConfig) -> int:
    """Agents a run creates in all: P + T x generations (failed agents included)."""
    return cfg.population + cfg.tournaments_per_generation * cfg.generations


def completed(records: Sequence[AgentRecord]) -> list[AgentRecord]:
    """Agents that ever finished training, in completion order (the age order of the window)."""
    return sorted((r for r in records if r.order is not None), key=lambda r: r.order)


def window(records: Sequence[AgentRecord], population: int,
           per_generation: int) -> tuple[int, list[AgentRecord]]:
    """(G, the agents selectable in generation G): completion orders [T*G, Q), status 'done'.

    Q counts every agent that was given a completion order, so an agent marked failed after it
    finished (a genome found unreadable in the store) keeps its place in the age order but
    leaves the window.
    """
    done = completed(records)
    q = len(done)
    g = generation(q, population, per_generation)
    start = per_generation * g
    return g, [r for r in done[start:] if r.status == "done"]


def older(records: Sequence[AgentRecord], population: int,
          per_generation: int) -> list[AgentRecord]:
    """The agents that have aged out of generation G's window: completion orders [0, T*G),
    status 'done', oldest first (novelty's archive; the history speciation replays)."""
    done = completed(records)
    g = generation(len(done), population, per_generation)
    return [r for r in done[:per_generation * g] if r.status == "done"]


def draw(window_records: Sequence[AgentRecord], rng: np.random.Generator,
         participants: int) -> list[AgentRecord]:
    """`participants` agents drawn uniformly with replacement from the window, in draw order."""
    if not window_records:
        raise ValueError("cannot draw a tournament from an empty window")
    if participants < 1:
        raise ValueError(f"a tournament needs >= 1 participant, got {participants}")
    picks = rng.integers(0, len(window_records), size=participants)
    return [window_records[int(i)] for i in picks]


def winner(drawn: Sequence[AgentRecord]) -> AgentRecord:
    """The participant with the highest fitness; ties go to the first drawn."""
    if not drawn:
        raise ValueError("a tournament without participants has no winner")
    best = drawn[0]
    for r in drawn[1:]:
        if _fitness(r) > _fitness(best):
            best = r
    return best


def tournament(window_records: Sequence[AgentRecord], rng: np.random.Generator,
               participants: int) -> AgentRecord:
    """The winner of one tournament drawn from the window."""
    return winner(draw(window_records, rng, participants))


def _fitness(r: AgentRecord) -> float:
    if r.fitness is None or not np.isfinite(r.fitness):
        return float("-inf")
    return float(r.fitness)


def finalist(drawn: Sequence[AgentRecord], fitness: dict[str, float], decided: set[str],
             margin: float) -> tuple[AgentRecord, bool]:
    """(the tournament's winner, whether it must be trained again first), `evolution.
    finalist_seeds`: participants ranked by `fitness` (an agent's mean over its trainings;
    missing: its record's fitness), ties to the first drawn. A winner whose lead over the best
    other participant is below `margin` and that is not in `decided` (its extra trainings all
    ended) must be trained again; once it is, the tournament is decided on the means, and a new
    winner that is close is trained again in turn (each agent at most once, so it ends)."""
    if not drawn:
        raise ValueError("a tournament without participants has no winner")

    def score(r: AgentRecord) -> float:
        return fitness.get(r.id, _fitness(r))

    ranked: list[AgentRecord] = []
    for r in drawn:  # distinct, in draw order, then by score (stable: ties to the first drawn)
        if all(o.id != r.id for o in ranked):
            ranked.append(r)
    ranked.sort(key=lambda r: -score(r))
    best = ranked[0]
    if len(ranked) == 1 or best.id in decided:
        return best, False
    return best, score(best) - score(ranked[1]) < margin

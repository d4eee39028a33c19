"""The null models of darlei.analysis.nulls: aging windows rebuilt from the records, surviving
ancestors with random parents, and random search beside the mutation cycles."""

from __future__ import annotations

import dataclasses

import pytest

from darlei.analysis import frames, nulls
from tests import neutral_support as sim
from tests.analysis_population import population

P, T = 60, 30


@pytest.fixture(scope="module")
def run():
    # mutations that help a little, so selection has a purpose; 360 agents
    return sim.evolve(effect=0.02, population=P, per_generation=T)[0]


def test_each_childs_window_holds_its_parent(run):
    wins = nulls.windows(run, T)
    children = [r for r in run if r.parent_id is not None]
    assert set(wins) == {r.id for r in children}
    for c in children:
        assert c.parent_id in wins[c.id]
        q = c.created  # one worker: every agent made before it had finished
        assert len(wins[c.id]) == q - T * (c.generation - 1)
    # without times, the agents done among those created before
    untimed = [dataclasses.replace(r, created_at=None) for r in run]
    assert nulls.windows(untimed, T) == wins


def test_random_parents_keep_more_ancestors_than_the_tournament(run):
    bands = nulls.random_parent_ancestors(run, T, seed=3)
    assert [b.generation for b in bands] == list(range(sim.GENERATIONS + 1))
    assert bands[0].low == bands[0].high == P  # the initial population is itself
    own = [s.surviving_ancestors for s in frames.generation_stats(run, descriptor=lambda _: None)]
    assert [b.run for b in bands] == own
    last = bands[-1]
    assert last.run < last.low <= last.median <= last.high  # selection, not the schedule
    assert all(b.low <= b.median <= b.high for b in bands)
    assert nulls.random_parent_ancestors(run, T, seed=3) == bands  # from the run's seed
    assert nulls.random_parent_ancestors(run, T, seed=4) != bands


def test_random_search_has_no_parents_and_no_ancestor_null():
    fresh = [dataclasses.replace(r, parent_id=None, mutation="random") for r in population()]
    assert not nulls.has_parents(fresh) and nulls.has_parents(population())
    assert nulls.random_parent_ancestors(fresh, 2, seed=0) == []


def test_the_expected_best_of_n_random_bodies():
    assert nulls.expected_best([3.0, 1.0, 2.0], 1) == pytest.approx(2.0)
    # max of 2 draws: 1 with 1/9, 2 with 3/9, 3 with 5/9
    assert nulls.expected_best([1.0, 2.0, 3.0], 2) == pytest.approx(22 / 9)
    assert nulls.expected_best([1.0, 2.0, 3.0], 1000) == pytest.approx(3.0)


def test_random_search_beside_the_mutation_cycles():
    pop = population()
    random = [dataclasses.replace(r, parent_id=None, mutation="random") for r in pop]
    ref = nulls.random_reference(pop, random)
    fits = [r.fitness for r in pop if r.status == "done"]
    assert ref.mean == pytest.approx(sum(fits) / len(fits))
    # the evolved run has 3 done agents at 0 cycles, 3 at 1 and 2 at 2
    assert frames.agents_per_cycle(pop) == {0: 3, 1: 3, 2: 2}
    assert ref.best_of == {c: pytest.approx(nulls.expected_best(fits, n))
                           for c, n in {0: 3, 1: 3, 2: 2}.items()}
    assert nulls.random_reference(pop, [r for r in random if r.status == "failed"]) is None

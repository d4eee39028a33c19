"""Mutation effects against run and retrained parents, the clustered SE and the neutral bands
(darlei.analysis.mutations), by hand and on evolutions whose truth is known."""

from __future__ import annotations

import dataclasses
import math

import pytest

from darlei.analysis import mutations
from darlei.seeding import derive_seed
from darlei.store.retrains import Retrain, fresh, noise_seeds
from tests import neutral_support as sim
from tests.analysis_population import population


def test_mutation_effects_are_child_minus_parent_by_operator():
    pop = [dataclasses.replace(r, mutation={"d": "dof", "h": "dof", "j": None}.get(r.id, r.mutation))
           for r in population()]
    # d-a = 5 (dof), e-b = -10, g-d = 15, h-d = -3 (dof), j-c = 2.5 (no operator recorded);
    # f failed and has no effect
    deltas = mutations.run_deltas(pop)
    assert [(d.operator, d.parent, d.child, d.value) for d in deltas] == [
        ("dof", "a", "d", 5.0), ("grow_limb", "b", "e", -10.0), ("grow_limb", "d", "g", 15.0),
        ("dof", "d", "h", -3.0), ("unknown", "c", "j", 2.5)]
    rows = {m.operator: m for m in mutations.effects(deltas)}
    assert list(rows) == ["dof", "grow_limb", "unknown", "all"]
    assert rows["dof"].children == 2 and rows["dof"].parents == 2
    assert rows["dof"].mean == pytest.approx(1.0)
    assert rows["dof"].se == pytest.approx(4.0)  # two parents of one child: sd sqrt(32) / sqrt(2)
    assert rows["dof"].worse == 0.5 and rows["unknown"].se is None
    assert rows["all"].children == 5 and rows["all"].parents == 4
    assert rows["all"].mean == pytest.approx(9.5 / 5)
    assert rows["all"].median == 2.5 and rows["all"].worse == pytest.approx(0.4)
    assert rows["all"].band is None  # no noise given, no band
    assert mutations.effects(mutations.run_deltas([r for r in pop if r.parent_id is None])) == []


def test_the_standard_error_is_clustered_by_parent():
    def d(parent: str, value: float) -> mutations.Delta:
        return mutations.Delta("gear", parent, f"{parent}{value}", value)

    # a's children 1 and 1, b's 4: mean 2; residual sums a -2, b +2;
    # var = G/(G-1) x (4 + 4) / n^2 = 2 x 8 / 9
    assert mutations.clustered_se([d("a", 1), d("a", 1), d("b", 4)]) \
        == pytest.approx(math.sqrt(16 / 9))
    # children that cancel within each parent: no spread between parents
    assert mutations.clustered_se([d("a", 1), d("a", 3), d("b", 2)]) == pytest.approx(0.0)
    assert mutations.clustered_se([d("a", 1), d("a", 3)]) is None  # one parent


def test_against_the_retrained_parent_and_the_noise_of_the_retrainings():
    pop = population()
    seed = 0
    s1, s2 = noise_seeds(seed, "d", 2)
    rows = [Retrain("d", s1, "done", fitness=13.0), Retrain("d", s2, "done", fitness=15.0),
            Retrain("d", derive_seed(seed, "finalist", "d", 1), "done", fitness=100.0),
            Retrain("a", noise_seeds(seed, "a", 1)[0], "failed")]
    assert [r.seed for r in fresh(rows, seed)] == [s1, s2]  # no finalist, no failed one
    deltas = mutations.retrained_deltas(pop, rows, seed)
    # d retrained: 14; its children g 30 and h 12
    assert [(d.child, d.value) for d in deltas] == [("g", 16.0), ("h", -2.0)]
    noise = mutations.training_noise(rows, seed)
    # 13 and 15 about 14, scaled by sqrt(2 / 1), both signs
    assert noise.bodies == 1 and sorted(noise.deviations) == pytest.approx(
        [-math.sqrt(2)] * 2 + [math.sqrt(2)] * 2)
    assert noise.sd == pytest.approx(math.sqrt(2))
    assert mutations.training_noise(rows[2:], seed) is None


@pytest.fixture(scope="module")
def neutral():
    records, rows, _ = sim.evolve(effect=0.0)
    return mutations.analyse(records, rows, sim.config())


def test_neutral_mutations_look_harmful_against_the_run_fitness_and_the_band_says_so(neutral):
    naive = {e.operator: e for e in neutral.against_run}["all"]
    fair = {e.operator: e for e in neutral.against_retrained}["all"]
    assert neutral.noise.sd == pytest.approx(sim.NOISE, rel=0.25)
    # the winners' one training was lucky: neutral children fall below it on average
    assert naive.mean < 0 and naive.worse > 0.5
    assert naive.band.high < 0 and naive.band.holds(naive.mean)
    assert naive.worse_band.holds(naive.worse) and naive.worse_band.low > 0.5
    # against the retrained parent the luck is fresh on both sides: centred on 0
    assert fair.band.low < 0 < fair.band.high and fair.band.holds(fair.mean)
    for e in neutral.against_retrained:
        assert e.band.holds(e.mean), e


def test_a_harmful_mutation_falls_outside_both_bands():
    records, rows, _ = sim.evolve(effect=-0.15)
    a = mutations.analyse(records, rows, sim.config())
    for rows_ in (a.against_run, a.against_retrained):
        e = {x.operator: x for x in rows_}["all"]
        assert e.mean < e.band.low, e


def test_the_bands_are_drawn_from_the_run_seed(neutral):
    records, rows, _ = sim.evolve(effect=0.0)
    assert mutations.analyse(records, rows, sim.config()) == neutral
    ev = sim.config().evolution
    same = mutations.selected_band(records, rows, neutral.run_deltas, ev, 3,
                                    neutral.noise)
    other = mutations.selected_band(records, rows, neutral.run_deltas, ev, 4,
                                     neutral.noise)
    assert same["all"] == (neutral.against_run[-1].band, neutral.against_run[-1].worse_band)
    assert other["all"] != same["all"]

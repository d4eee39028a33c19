"""The analysis tables equal values computed by hand on a population with a known lineage."""

from __future__ import annotations

import dataclasses
import json

import pytest

from darlei.analysis import frames, genomes
from darlei.errors import RunError
from tests.analysis_population import genome, limb, pair, population


def test_mutation_cycles_and_ancestors():
    pop = population()
    assert frames.mutation_cycles(pop) == {
        "a": 0, "b": 0, "c": 0, "d": 1, "e": 1, "f": 1, "g": 2, "h": 2, "j": 1}
    assert frames.initial_ancestors(pop) == {
        "a": "a", "b": "b", "c": "c", "d": "a", "e": "b", "f": "a", "g": "a", "h": "a", "j": "c"}
    assert frames.lineage(pop, "g") == ["a", "d", "g"]
    assert frames.children(pop)["d"] == ["g", "h"]
    assert frames.children(pop)["g"] == []


def test_improvements_against_the_oldest_ancestor():
    imp = frames.improvements(population())
    assert imp["a"] == 0.0
    assert imp["d"] == pytest.approx(50.0)
    assert imp["e"] == pytest.approx(-50.0)
    assert imp["g"] == pytest.approx(200.0)
    assert imp["h"] == pytest.approx(20.0)
    assert imp["j"] == pytest.approx(50.0)  # -2.5 against -5: better, relative to |-5|
    assert imp["f"] is None  # failed: no fitness


def test_parents_count_their_done_children():
    # d: g and h; a: d (f failed, not counted); b: e; c: j; the most children first
    assert frames.parents(population()) == {"d": 2, "a": 1, "b": 1, "c": 1}
    assert list(frames.parents(population())) == ["d", "a", "b", "c"]


def test_the_best_of_the_most_distinct_lineages():
    pop = population()

    def ids(k: int) -> list[str]:
        return [r.id for r in frames.distinct_lineage_bests(pop, k)]

    # three initial lines: a's (a d f g h), b's (b e), c's (c j); the best of each
    assert ids(2) == ["g", "b"]
    assert ids(3) == ["g", "b", "j"]
    # four: the oldest line, a's, is split into a alone, d's line and f's (no done agent)
    assert ids(4) == ["g", "b", "a", "j"]
    # five: then b's, into b alone and e's line (e ties a at 10: the older first)
    assert ids(5) == ["g", "b", "a", "e", "j"]
    # more than the tree can give: every line split down to single agents, each done one chosen
    assert ids(20) == [r.id for r in frames.best_agents(pop, 20)]
    assert len(ids(20)) == sum(r.status == "done" for r in pop) == 8


def test_random_search_agents_are_each_a_lineage_of_their_own():
    fresh = [dataclasses.replace(r, parent_id=None, mutation=None) for r in population()]
    assert [r.id for r in frames.distinct_lineage_bests(fresh, 4)] \
        == [r.id for r in frames.best_agents(fresh, 4)]


def test_agents_per_cycle_counts_done_agents_by_default():
    pop = population()
    assert frames.agents_per_cycle(pop) == {0: 3, 1: 3, 2: 2}
    assert frames.agents_per_cycle(pop, ("done", "failed")) == {0: 3, 1: 4, 2: 2}
    points = {p.id: p for p in frames.cycle_points(pop)}
    assert set(points) == {"a", "b", "c", "d", "e", "g", "h", "j"}
    assert points["g"].cycles == 2 and points["g"].fitness == 30.0


def test_generation_stats():
    rows = frames.generation_stats(population())
    assert [r.generation for r in rows] == [0, 1, 2]
    assert [r.agents for r in rows] == [3, 3, 3]
    assert [r.failed for r in rows] == [0, 1, 0]
    assert [r.best for r in rows] == [20.0, 15.0, 30.0]
    assert [r.median for r in rows] == [10.0, 12.5, 12.0]
    assert [r.surviving_ancestors for r in rows] == [3, 2, 2]
    # gen 0: a = a mirror pair, b = torso limb with a child + torso limb, c = one limb
    assert rows[0].topologies == 3
    # gen 2: g = pair + a chain, h = pair + one limb, j = one limb
    assert rows[2].topologies == 3
    # gen 0, the strategies' genome distance (limbs matched by id; body fields all equal):
    # d(a, c) = 1 (a's limb 1) + 0.5 (limb 0: twin) + 0.5 * 45/180 (its direction) = 1.625;
    # d(b, c) = 2 (b's limbs 1, 2) + 0.25 * 0.1 / 0.2 (limb 0's length) = 2.125;
    # d(a, b) = 1 (limb 2) + (0.5 + 0.125 + 0.125) (limb 0) + 1 (limb 1, capped) = 2.75
    assert rows[0].mean_distance == pytest.approx((1.625 + 2.125 + 2.75) / 3)


def test_best_agents_and_missing_parents():
    pop = population()
    assert [r.id for r in frames.best_agents(pop, 3)] == ["g", "b", "d"]
    # A child whose parent is not in the store counts from the oldest agent that is.
    orphan = dataclasses.replace(pop[6], parent_id="gone")
    assert frames.mutation_cycles([orphan]) == {"g": 0}
    with pytest.raises(RunError, match="no agent"):
        frames.lineage(pop, "zz")


def test_a_lineage_cycle_is_an_error():
    pop = population()
    a = dataclasses.replace(pop[0], parent_id="d")
    with pytest.raises(RunError, match="loops"):
        frames.mutation_cycles([a, *pop[1:]])


def test_genome_descriptor_ignores_order_and_identity():
    # A = torso limb pointing down (0.2) carrying B at its end (along +x, 0.3); C = torso limb
    # pointing back and down (0.4)
    one = genomes.describe(genome("x", None, [
        limb(0, None, 0, 180, 0.2), limb(1, 0, 0, 90, 0.3), limb(2, None, 180, 135, 0.4)]))
    # the same tree grown in another order, with other limb ids
    two = genomes.describe(genome("y", "x", [
        limb(3, None, 180, 135, 0.4), limb(5, None, 0, 180, 0.2), limb(8, 5, 0, 90, 0.3)]))
    # torso children sorted: "(torso:0,180..." < "(torso:180,135)" ('0' < '1')
    assert one.topology == two.topology == "((torso:0,180(end:0,90))(torso:180,135))"
    assert one.num_limbs == 3 and genomes.distance(one, one) == 0.0
    # the distance matches limbs by their stable ids: the regrown tree shares none of them
    assert genomes.distance(one, two) == pytest.approx(6.0)
    three = genomes.describe(genome("z", None, [limb(0, None, 0, 180, 0.2),
                                                limb(1, 0, 0, 90, 0.3)]))
    assert one.topology != three.topology
    assert genomes.distance(one, three) == pytest.approx(1.0)  # limb 2 deleted
    # a mirror pair with other twin ids has the same body plan
    four = genomes.describe(genome("p", None, [*pair(0, 0.3), limb(2, None, 0, 180, 0.2)]))
    five = genomes.describe(genome("q", None, [limb(0, None, 0, 180, 0.2), *pair(4, 0.3)]))
    assert four.topology == five.topology == "((torso:0,180)(torso:270,135)(torso:90,135))"
    # a corrupted genome in the store (not JSON, or JSON that is not a valid genome) is skipped
    assert genomes.describe("not json") is None
    bad = json.loads(genome("w", None, [limb(0, None, 0, 135, 0.2)]))
    bad["limbs"][0]["theta"] = 45  # a lone limb turned out of the symmetry plane
    assert genomes.describe(json.dumps(bad)) is None
    assert genomes.mean_pairwise_distance([one]) is None


def test_topology_follows_the_body_plan_of_unimal_genomes():
    from darlei.config import MorphologyConfig
    from darlei.morphology.sample import initial_pool

    pool = initial_pool(MorphologyConfig(), 3, seed=1)
    descs = [genomes.describe(g.to_json()) for g in pool]
    assert all(d is not None and d.num_limbs == g.num_limbs for d, g in zip(descs, pool, strict=True))
    # pool[0] is a mirror pair at the torso: edit both twins so that the body stays symmetric
    base = pool[0]
    lb = base.limbs[0]
    twin = base.limb(lb.twin)

    def edited(**change):
        theta = change.pop("theta", lb.theta)
        return base.with_limbs(
            [dataclasses.replace(lb, theta=theta, **change),
             dataclasses.replace(twin, theta=(360 - theta) % 360, **change),
             *(x for x in base.limbs if x.id not in (lb.id, twin.id))]).with_id("copy")

    # a copy with another id and a limb pair made longer has the same plan, and differs in parts
    copy = genomes.describe(edited(length=0.123).to_json())
    assert copy.topology == descs[0].topology
    # one limb pair 0.123 m instead of its length l: 2 x 0.25 x |l - 0.123| / 0.2
    assert genomes.distance(copy, descs[0]) == pytest.approx(2 * 0.25 * abs(lb.length - 0.123)
                                                             / 0.2)
    # turning a limb pair changes the plan
    assert genomes.describe(edited(theta=(lb.theta + 45) % 360).to_json()).topology \
        != descs[0].topology

"""The analysis tables equal values computed by hand on a population with a known lineage."""

from __future__ import annotations

import dataclasses
import json

import pytest

from darlei.analysis import frames, genomes
from darlei.errors import RunError
from tests.analysis_population import genome, population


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
    # gen 0: a = two torso limbs, b = torso limb with a child + torso limb, c = one limb
    assert rows[0].topologies == 3
    # gen 2: g has a chain, h is two torso limbs, j is one limb
    assert rows[2].topologies == 3
    assert 0.0 < rows[0].mean_distance <= 1.0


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
    one = genomes.describe(genome("x", None, [(-1, 0.2), (0, 0.3), (-1, 0.4)]))
    # the same tree with limbs listed in another order (indices renumbered)
    other = json.loads(genome("y", "x", [(-1, 0.4), (-1, 0.2), (1, 0.3)]))
    two = genomes.describe(json.dumps(other))
    assert one.topology == two.topology == "((())())"
    assert genomes.distance(one, one) == 0.0
    three = genomes.describe(genome("z", None, [(-1, 0.2), (-1, 0.3)]))
    assert one.topology != three.topology
    # parts: {0.2, 0.3, 0.4, body} vs {0.2, 0.3, body}: intersection 3, union 4
    assert genomes.distance(one, three) == pytest.approx(0.25)
    assert genomes.describe("not json") is None
    assert genomes.mean_pairwise_distance([one]) is None


def test_topology_follows_the_body_plan_of_unimal_genomes():
    from darlei.config import MorphologyConfig
    from darlei.morphology.sample import initial_pool

    pool = initial_pool(MorphologyConfig(), 3, seed=1)
    descs = [genomes.describe(g.to_json()) for g in pool]
    assert all(d is not None and d.num_limbs == g.num_limbs for d, g in zip(descs, pool, strict=True))
    # a copy with another id and a limb made longer has the same plan, and differs in parts
    data = json.loads(pool[0].to_json())
    data["id"] = "copy"
    data["limbs"][0]["length"] = 0.123
    copy = genomes.describe(json.dumps(data))
    assert copy.topology == descs[0].topology
    assert 0.0 < genomes.distance(copy, descs[0]) < 1.0
    # turning a limb changes the plan
    data["limbs"][0]["theta"] = (data["limbs"][0]["theta"] + 45) % 360
    assert genomes.describe(json.dumps(data)).topology != descs[0].topology

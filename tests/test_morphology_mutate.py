"""Each mutation operator's effect and eligibility, the growth rules and the pool."""

from collections import Counter

import numpy as np
import pytest
from test_morphology_genome import XY, X, make, pair_at_torso

from darlei import seeding
from darlei.config import MorphologyConfig
from darlei.morphology import mutate as mm
from darlei.morphology.genome import Hinge, Limb, canonical_form
from darlei.morphology.sample import initial_pool, sample_genome
from darlei.morphology.validate import check_rules, validate

CFG = MorphologyConfig()


def base():
    """Torso pair, a straight-down leg with a mirrored pair of feet at its end: 5 limbs."""
    genome = make([*pair_at_torso(0, theta=90, phi=90, hinges=XY),
                   Limb(2, None, "torso", 0, 180, 0.2, X),
                   Limb(3, 2, "end", 45, 135, 0.2, XY, twin=4),
                   Limb(4, 2, "end", 315, 135, 0.2, XY, twin=3)])
    check_rules(genome, CFG)
    return genome


def rngs(n, key):
    return (seeding.rng(5, key, i) for i in range(n))


def test_eligibility_follows_the_limb_count():
    one = make([Limb(0, None, "torso", 0, 180, 0.2, X)])
    assert "delete_limb" not in mm.eligible_operators(one, CFG)
    assert mm.eligible_operators(make([]), CFG) == ["grow_limb"]
    assert len(mm.eligible_operators(base(), CFG)) == 7
    full = MorphologyConfig(max_limbs=5)
    assert "grow_limb" not in mm.eligible_operators(base(), full)
    assert mm.grow_limb(base(), full, np.random.default_rng(0)) is None


def test_operator_choice_is_uniform_over_eligible_ones():
    genome = base()
    counts = Counter(mm.mutate(genome, CFG, rng, "c").mutation for rng in rngs(420, "uniform"))
    assert set(counts) == set(mm.OPERATORS)
    assert all(35 <= c <= 85 for c in counts.values()), counts  # 60 expected, > 3 sigma


def test_grow_limb_adds_a_symmetric_in_plane_limb_or_mirrored_pair():
    genome = base()
    for rng in rngs(40, "grow"):
        child = mm.grow_limb(genome, CFG, rng)
        assert child is not None
        new = [lb for lb in child.limbs if lb.id >= genome.next_limb_id]
        assert child.limbs[:5] == genome.limbs and len(new) in (1, 2)
        assert child.next_limb_id == genome.next_limb_id + len(new)
        if len(new) == 2:
            a, b = new
            assert (a.twin, b.twin) == (b.id, a.id) and a.length == b.length
            assert a.hinges == b.hinges and b.theta == (360 - a.theta) % 360
            parent = a.parent
            if parent is not None and genome.limb(parent).twin is not None:
                assert b.parent == genome.limb(parent).twin  # mirrored sites (Q1 fixed)
        else:
            assert new[0].theta in (0, 180) or new[0].phi == 180
        check_rules(child, CFG)


def test_q1_children_of_mirrored_limbs_may_point_sideways():
    seen = set()
    genome = base()
    for rng in rngs(300, "q1"):
        child = mm.grow_limb(genome, CFG, rng)
        for limb in child.limbs[5:]:
            if limb.parent in (0, 1, 3, 4):
                seen.add(limb.direction)
    assert any(theta not in (0, 180) and phi != 180 for theta, phi in seen)


def test_delete_limb_removes_a_leaf_group_and_keeps_ids():
    genome = base()
    results = {tuple(lb.id for lb in mm.delete_limb(genome, CFG, rng).limbs)
               for rng in rngs(40, "delete")}
    assert results == {(2, 3, 4), (0, 1, 2)}  # limb 2 has children: never deleted
    child = mm.delete_limb(genome, CFG, np.random.default_rng(1))
    assert child.next_limb_id == genome.next_limb_id


def test_limb_params_changes_one_group_length_and_revalidates():
    genome = base()
    for rng in rngs(30, "length"):
        child = mm.limb_params(genome, CFG, rng)
        changed = [a.id for a, b in zip(genome.limbs, child.limbs, strict=True) if a != b]
        assert changed in ([], [0, 1], [2], [3, 4])
        for a, b in zip(genome.limbs, child.limbs, strict=True):
            assert (a.theta, a.phi, a.parent, a.site, a.hinges) == \
                (b.theta, b.phi, b.parent, b.site, b.hinges)
        check_rules(child, CFG)


def test_group_operators_change_pairs_identically():
    genome = base()
    for op in ("joint_angle", "gear", "dof"):
        counts = Counter()
        for rng in rngs(40, op):
            child = mm.OPERATORS[op](genome, CFG, rng)
            for group in child.groups():
                assert len({child.limb(i).hinges for i in group}) == 1
            changed = sum(genome.limb(g[0]).hinges != child.limb(g[0]).hinges
                          for g in genome.groups())
            counts[changed > 1] += 1
            assert [lb.length for lb in child.limbs] == [lb.length for lb in genome.limbs]
            if op != "dof":
                assert [[h.axis for h in lb.hinges] for lb in child.limbs] == \
                    [[h.axis for h in lb.hinges] for lb in genome.limbs]
        assert counts[True] > 5 and counts[False] > 5  # "all groups" and "one group" both occur


def test_density_redraws_both_densities():
    genome = base()
    seen = {(c.torso_density, c.limb_density)
            for c in (mm.density(genome, CFG, rng) for rng in rngs(60, "dens"))}
    assert len(seen) > 10 and all(t in CFG.densities and d in CFG.densities for t, d in seen)


def test_mutate_returns_a_valid_different_child_with_lineage():
    genome = base().with_id("p")
    for rng in rngs(20, "mutate"):
        child = mm.mutate(genome, CFG, rng, "c")
        assert (child.id, child.parent_id) == ("c", "p") and child.mutation in mm.OPERATORS
        assert not child.body_equal(genome)
        validate(child, CFG)


def test_mutate_falls_back_to_an_operator_that_can_change_the_body():
    """With one value per parameter only `dof` (x/y/xy) can change a one-limb body."""
    narrow = MorphologyConfig(max_limbs=1, limb_lengths=(0.2,), densities=(600.0,),
                              gears=(150.0,), joint_ranges=((-30, 30),))
    genome = make([Limb(0, None, "torso", 0, 180, 0.2, (Hinge("x", (-30, 30), 150.0),))],
                  torso_density=600.0, limb_density=600.0)
    assert {mm.mutate(genome, narrow, rng, "c").mutation for rng in rngs(10, "fb")} == {"dof"}
    with pytest.raises(mm.MutationError, match="no mutation operator"):
        mm.mutate(genome, MorphologyConfig(**{**narrow.__dict__, "mutation_attempts": 0}),
                  np.random.default_rng(0), "c")


def test_sampling_is_deterministic_and_seed_dependent():
    a = sample_genome(CFG, seeding.rng(3, "s"), "a")
    assert a == sample_genome(CFG, seeding.rng(3, "s"), "a")
    assert not a.body_equal(sample_genome(CFG, seeding.rng(4, "s"), "a"))


def test_initial_pool_is_unique_deterministic_and_seeded_per_candidate():
    pool = initial_pool(CFG, 12, seed=8)
    assert len(pool) == 12 and len({canonical_form(g) for g in pool}) == 12
    assert [g.to_json() for g in pool] == [g.to_json() for g in initial_pool(CFG, 12, seed=8)]
    assert [g.id for g in pool] != [g.id for g in initial_pool(CFG, 12, seed=9)]
    first = pool[0]
    index = int(first.id[1:])  # candidate i is grown from rng(seed, "candidate", i) (Q8)
    again = sample_genome(CFG, seeding.rng(8, "candidate", index), first.id)
    assert again == first
    calls = []
    initial_pool(CFG, 2, seed=8, progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (22, 22)  # 20 candidates grown, then the 2 creatures checked


def test_pool_fills_with_duplicates_when_too_few_unique_bodies():
    tiny = MorphologyConfig(max_limbs=1, init_limbs=(1, 1), limb_lengths=(0.2,),
                            candidate_factor=1)  # at most 5 directions x 3 joint options
    pool = initial_pool(tiny, 40, seed=1)
    assert len(pool) == 40 and len({canonical_form(g) for g in pool}) <= 15

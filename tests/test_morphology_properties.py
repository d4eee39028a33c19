"""Property tests over many seeds: every sampled and mutated genome is a valid UNIMAL creature."""

import mujoco
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from darlei import seeding
from darlei.config import MorphologyConfig
from darlei.errors import GenomeError
from darlei.morphology.genome import Genome, check_symmetry
from darlei.morphology.mjcf import to_model, to_xml
from darlei.morphology.mutate import OPERATORS, mutate
from darlei.morphology.sample import sample_genome
from darlei.morphology.validate import check_settles, validate

CFG = MorphologyConfig()
seeds = st.integers(min_value=0, max_value=2**32 - 1)


def assert_valid_creature(genome: Genome) -> None:
    validate(genome, CFG)  # rules + settle check
    assert 1 <= genome.num_limbs <= CFG.max_limbs
    check_symmetry(genome)
    assert Genome.from_json(genome.to_json()) == genome
    assert Genome.from_json(genome.to_json()).to_json() == genome.to_json()
    model = to_model(genome, CFG)
    assert model.nu == genome.num_joints and model.nbody == genome.num_limbs + 2
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert abs(data.subtree_com[1][1]) < 1e-9  # MuJoCo agrees the body is symmetric


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_every_sampled_genome_is_a_valid_creature(seed):
    genome = sample_genome(CFG, seeding.rng(seed, "prop"), "s")
    assert_valid_creature(genome)


@settings(max_examples=25, deadline=None)
@given(seeds, st.integers(min_value=1, max_value=6))
def test_every_mutated_genome_is_a_valid_creature(seed, generations):
    genome = sample_genome(CFG, seeding.rng(seed, "prop"), "p0")
    for k in range(generations):
        child = mutate(genome, CFG, seeding.rng(seed, "mutate", k), f"p{k + 1}")
        assert child.parent_id == genome.id and child.mutation in OPERATORS
        assert not child.body_equal(genome)
        assert_valid_creature(child)
        genome = child


@settings(max_examples=15, deadline=None)
@given(seeds)
def test_same_seed_same_genome_and_mjcf_bytes(seed):
    a = sample_genome(CFG, seeding.rng(seed, "det"), "d")
    b = sample_genome(CFG, seeding.rng(seed, "det"), "d")
    assert a == b and a.to_json() == b.to_json() and to_xml(a, CFG) == to_xml(b, CFG)
    ca = mutate(a, CFG, seeding.rng(seed, "det-m"), "e")
    cb = mutate(b, CFG, seeding.rng(seed, "det-m"), "e")
    assert ca == cb and to_xml(ca, CFG) == to_xml(cb, CFG)


def test_other_seeds_give_other_creatures():
    bodies = {sample_genome(CFG, seeding.rng(s, "det"), "d").to_json() for s in range(20)}
    assert len(bodies) == 20


def test_settle_check_rejects_velocities_above_the_bound():
    genome = sample_genome(CFG, seeding.rng(1, "boom"), "boom")
    check_settles(genome, CFG)
    with pytest.raises(GenomeError, match="velocity .* exceeds"):
        check_settles(genome, MorphologyConfig(settle_max_velocity=1e-3))  # it falls 5 cm

"""The genome distance: a pseudometric on bodies, with bounded steps per mutation."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from darlei import config as cfg
from darlei.morphology import distance as dist
from darlei.morphology.distance import direction_angle, genome_distance
from darlei.morphology.genome import Genome, Hinge, Limb
from darlei.morphology.mutate import mutate
from darlei.morphology.sample import initial_pool

MORPH = cfg.MorphologyConfig()


@pytest.fixture(scope="module")
def family() -> list[Genome]:
    """Samples of the initial pool, their children and grandchildren (ids preserved)."""
    pool = initial_pool(MORPH, 8, 3)
    out = list(pool)
    for k, g in enumerate(pool):
        child = mutate(g, MORPH, np.random.default_rng(k), f"c{k}")
        out += [child, mutate(child, MORPH, np.random.default_rng(100 + k), f"d{k}")]
    return out


def test_identical_bodies_are_at_zero(family: list[Genome]) -> None:
    for g in family:
        assert genome_distance(g, g) == 0.0
        assert genome_distance(g, g.with_id("other", "someone", "gear")) == 0.0


def test_symmetric_and_triangle(family: list[Genome]) -> None:
    for a, b in itertools.combinations(family, 2):
        assert genome_distance(a, b) == pytest.approx(genome_distance(b, a), abs=1e-12)
        if not a.body_equal(b):
            assert genome_distance(a, b) > 0
    for a, b, c in itertools.permutations(family[:12], 3):
        assert genome_distance(a, c) <= genome_distance(a, b) + genome_distance(b, c) + 1e-9


def test_one_mutation_moves_it_a_bounded_amount() -> None:
    pool = initial_pool(MORPH, 6, 11)
    density_bound = dist.DENSITY_WEIGHT * 2 * (max(MORPH.densities) - min(MORPH.densities)) \
        / dist.DENSITY_SCALE
    seen = set()
    for k in range(60):
        g = pool[k % len(pool)]
        child = mutate(g, MORPH, np.random.default_rng(k), f"c{k}")
        d = genome_distance(g, child)
        assert d > 0
        bound = {"grow_limb": 2.0, "delete_limb": 2.0, "limb_params": 2.0,
                 "density": density_bound}.get(child.mutation, float(g.num_limbs))
        assert d <= bound + 1e-9, (child.mutation, d)
        seen.add(child.mutation)
    assert len(seen) >= 5


def _limb(limb_id: int, **kw: object) -> Limb:
    base = dict(parent=None, site="torso", theta=0, phi=180, length=0.2,
                hinges=(Hinge("x", (-30, 30), 150.0),), twin=None)
    base.update(kw)
    return Limb(limb_id, **base)  # type: ignore[arg-type]


def test_hand_computed_costs() -> None:
    g = Genome("a", None, None, 0.1, 500.0, 0.05, 500.0, (_limb(0),), 1)
    # one more limb: topology cost 1
    grown = g.with_limbs([_limb(0), _limb(1, parent=0, site="end")], next_limb_id=2)
    assert genome_distance(g, grown) == pytest.approx(1.0)
    # longer by 0.1 m: 0.25 x 0.1 / 0.2
    longer = g.with_limbs([_limb(0, length=0.3)])
    assert genome_distance(g, longer) == pytest.approx(0.125)
    # gear +150 and limits shifted by 30 degrees each: 0.125 + 0.125 x 60 / 90
    hinge = g.with_limbs([_limb(0, hinges=(Hinge("x", (0, 60), 300.0),))])
    assert genome_distance(g, hinge) == pytest.approx(0.125 + 0.125 * 60 / 90)
    # shifted by 60 each: 0.125 + 0.125 x 120 / 90, capped at AXIS_COST = 0.25
    hinge = g.with_limbs([_limb(0, hinges=(Hinge("x", (30, 90), 300.0),))])
    assert genome_distance(g, hinge) == pytest.approx(dist.AXIS_COST)
    # a second axis: 0.25
    two = g.with_limbs([_limb(0, hinges=(Hinge("x", (-30, 30), 150.0),
                                         Hinge("y", (-30, 30), 150.0)))])
    assert genome_distance(g, two) == pytest.approx(0.25)
    # densities +500 each: 0.25 x 1000 / 500
    assert genome_distance(g, replace(g, torso_density=1000.0, limb_density=1000.0)) \
        == pytest.approx(0.5)
    # a limb changed in every way costs no more than deleting it and growing another
    wild = g.with_limbs([_limb(0, phi=90, length=2.0, hinges=(Hinge("y", (0, 90), 300.0),))])
    assert genome_distance(g, wild) == pytest.approx(dist.TOPOLOGY_COST)


def test_direction_angle() -> None:
    assert direction_angle((0, 180), (0, 180)) == 0.0
    assert direction_angle((0, 90), (180, 90)) == pytest.approx(np.pi)
    assert direction_angle((0, 90), (90, 90)) == pytest.approx(np.pi / 2)
    assert direction_angle((0, 90), (0, 180)) == pytest.approx(np.pi / 2)

"""Genome data: JSON round trip, malformed files, symmetry rules and the canonical form (Q9)."""

import json
import subprocess
import sys

import pytest

from darlei import seeding
from darlei.config import MorphologyConfig
from darlei.errors import GenomeError
from darlei.morphology.genome import Genome, Hinge, Limb, canonical_form
from darlei.morphology.sample import sample_genome
from darlei.morphology.validate import check_rules

CFG = MorphologyConfig()
X = (Hinge("x", (-30, 30), 150.0),)
XY = (Hinge("x", (-30, 30), 150.0), Hinge("y", (0, 60), 200.0))


def make(limbs, **kw):
    fields = dict(id="t", parent_id=None, mutation=None, torso_radius=0.1, torso_density=600.0,
                  limb_radius=0.05, limb_density=700.0)
    fields.update(kw)
    limbs = tuple(limbs)
    return Genome(limbs=limbs, next_limb_id=max((lb.id for lb in limbs), default=-1) + 1,
                  **fields)


def pair_at_torso(i, theta=90, phi=135, length=0.3, hinges=X):
    return [Limb(i, None, "torso", theta, phi, length, hinges, twin=i + 1),
            Limb(i + 1, None, "torso", 360 - theta, phi, length, hinges, twin=i)]


def sampled():
    return sample_genome(CFG, seeding.rng(11, "test"), "s0")


def test_json_round_trip_is_exact_and_deterministic():
    genome = sampled()
    text = genome.to_json()
    again = Genome.from_json(text)
    assert again == genome
    assert again.to_json() == text


def test_with_id_records_lineage():
    child = sampled().with_id("c1", "s0", "gear")
    assert (child.id, child.parent_id, child.mutation) == ("c1", "s0", "gear")
    with pytest.raises(GenomeError, match="genome id"):
        child.with_id("../evil")


def _edit(edit):
    data = json.loads(sampled().to_json())
    edit(data)
    return json.dumps(data)


def _cycle(d):
    d["limbs"][0]["parent"], d["limbs"][0]["site"] = d["limbs"][-1]["id"], "end"


def _too_many(d):
    d["limbs"] = [dict(d["limbs"][0], id=k, twin=None, theta=0, phi=180, parent=None,
                       site="torso") for k in range(11)]
    d["next_limb_id"] = 11


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(extra=1), "unknown key 'extra'"),
    (lambda d: d.pop("limbs"), "lacks key 'limbs'"),
    (lambda d: d.update(torso_density="heavy"), "torso_density must be a positive"),
    (lambda d: d.update(limbs={}), "limbs must be a list"),
    (lambda d: d["limbs"][0].update(theta=1.5), "theta must be an integer"),
    (lambda d: d["limbs"][0].update(phi=45), "phi = 45 is outside"),
    (lambda d: d["limbs"][0].update(site="knee"), "site must be one of"),
    (lambda d: d["limbs"][0]["joints"][0].update(axis="z"), "axis must be 'x' or 'y'"),
    (lambda d: d["limbs"][0]["joints"][0].update(range=[10, -10]), "low < high"),
    (lambda d: d["limbs"][0].update(wings=True), "unknown key 'wings'"),
    (lambda d: d.update(format="other/9"), "format must be"),
    (lambda d: d.update(id="a b"), "genome id"),
    (_cycle, "cycle"),
    (_too_many, "more than the limit 10"),
    (lambda d: d["limbs"][-1].update(parent=99, site="end"), "parent 99 does not exist"),
    (lambda d: d.update(next_limb_id=0), "next_limb_id"),
])
def test_malformed_genomes_are_rejected_with_the_reason(edit, message):
    with pytest.raises(GenomeError, match=message) as info:
        Genome.from_json(_edit(edit))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text", ["", "{", "[1, 2]", "null", '"genome"'])
def test_non_json_or_wrong_top_level_is_rejected(text):
    with pytest.raises(GenomeError):
        Genome.from_json(text)


def test_asymmetric_bodies_are_rejected():
    lone = make([Limb(0, None, "torso", 45, 135, 0.3, X)])
    with pytest.raises(GenomeError, match="leaves the symmetry plane"):
        Genome.from_dict(lone.to_dict())
    limbs = pair_at_torso(0)
    limbs[1] = Limb(1, None, "torso", 270, 135, 0.4, X, twin=0)
    with pytest.raises(GenomeError, match="not mirror images"):
        Genome.from_dict(make(limbs).to_dict())
    limbs[1] = Limb(1, None, "torso", 225, 135, 0.3, X, twin=0)
    with pytest.raises(GenomeError, match="not mirrored"):
        Genome.from_dict(make(limbs).to_dict())
    # a single limb under one twin breaks symmetry even if it points down
    limbs = [*pair_at_torso(0), Limb(2, 0, "end", 0, 180, 0.2, X)]
    with pytest.raises(GenomeError, match="hangs from mirrored limb"):
        Genome.from_dict(make(limbs).to_dict())


def test_isomorphic_trees_with_equal_parameters_are_the_same_creature():
    a = make([*pair_at_torso(0), Limb(2, None, "torso", 0, 180, 0.2, X),
              Limb(3, 2, "end", 0, 90, 0.3, XY)])
    # same body grown in another order, with other ids
    b = make([Limb(4, None, "torso", 0, 180, 0.2, X), Limb(5, 4, "end", 0, 90, 0.3, XY),
              *pair_at_torso(7)])
    assert canonical_form(a) == canonical_form(b)
    assert canonical_form(a, full=True) == canonical_form(b, full=True)
    # other gears: the same body, a different full genome
    c = make([*pair_at_torso(0), Limb(2, None, "torso", 0, 180, 0.2, X),
              Limb(3, 2, "end", 0, 90, 0.3, (XY[0], Hinge("y", (0, 60), 300.0)))])
    assert canonical_form(a) == canonical_form(c)
    assert canonical_form(a, full=True) != canonical_form(c, full=True)


def test_different_topology_with_the_same_directions_differs():
    """Upstream's direction-multiset descriptor (Q9) would call these equal."""
    chain = make([Limb(0, None, "torso", 0, 180, 0.2, X), Limb(1, 0, "end", 0, 90, 0.2, X)])
    star = make([Limb(0, None, "torso", 0, 180, 0.2, X), Limb(1, None, "torso", 0, 90, 0.2, X)])
    for genome in (chain, star):
        check_rules(genome, CFG)
    assert canonical_form(chain) != canonical_form(star)
    mid = make([Limb(0, None, "torso", 0, 180, 0.2, X), Limb(1, 0, "mid", 0, 90, 0.2, X)])
    assert canonical_form(chain) != canonical_form(mid)


def test_genome_layer_does_not_import_mujoco():
    code = ("import sys, darlei.morphology.genome, darlei.morphology.sample, "
            "darlei.morphology.mutate; sys.exit('mujoco' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0

"""MJCF output against the cross-team conventions, and the analytic geometry against MuJoCo (Q10)."""

import mujoco
import numpy as np
import pytest
from test_morphology_genome import XY, make, pair_at_torso

from darlei import seeding
from darlei.config import MorphologyConfig
from darlei.errors import GenomeError
from darlei.morphology import geometry
from darlei.morphology.genome import Limb
from darlei.morphology.mjcf import to_model, to_spec, to_xml
from darlei.morphology.sample import sample_genome
from darlei.morphology.validate import check_rules

CFG = MorphologyConfig()
SEEDS = range(6)


def genome_for(seed):
    return sample_genome(CFG, seeding.rng(seed, "mjcf-test"), f"m{seed}")


def name(model, objtype, i):
    return mujoco.mj_id2name(model, objtype, i)


@pytest.mark.parametrize("seed", SEEDS)
def test_conventions_hold_in_the_compiled_xml(seed):
    genome = genome_for(seed)
    model = mujoco.MjModel.from_xml_string(to_xml(genome, CFG))
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso/0")
    assert model.body_parentid[root] == 0
    free = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "root")
    assert model.jnt_type[free] == mujoco.mjtJoint.mjJNT_FREE and model.jnt_bodyid[free] == root
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert model.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_pos[floor][2] == 0
    assert model.nlight >= 1
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinges) == genome.num_joints == model.nu
    gears = {f"limb{h.axis}/{limb.id}": h.gear for limb in genome.limbs for h in limb.hinges}
    for a in range(model.nu):
        joint = model.actuator_trnid[a, 0]
        assert name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) == name(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        assert model.actuator_gear[a, 0] == pytest.approx(gears[name(model, mujoco.mjtObj.mjOBJ_JOINT, joint)])
        assert list(model.actuator_ctrlrange[a]) == [-1.0, 1.0]
        assert model.actuator_ctrllimited[a]
    assert np.allclose(model.dof_damping[6:], 1.0) and np.allclose(model.dof_armature[6:], 1.0)
    assert np.allclose(model.jnt_stiffness[hinges], 1.0) and model.jnt_limited[hinges].all()
    leaves = [b for b in range(1, model.nbody) if b not in set(model.body_parentid[1:])]
    assert sorted(name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in leaves) == \
        sorted(f"limb/{lb.id}" for lb in genome.leaves())
    for b in leaves:
        body = name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{body}/foot")
        assert site >= 0 and model.site_bodyid[site] == b and np.allclose(model.site_pos[site], 0)
        for kind, typ in (("force", mujoco.mjtSensor.mjSENS_FORCE),
                          ("torque", mujoco.mjtSensor.mjSENS_TORQUE)):
            sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{body}/{kind}")
            assert sensor >= 0 and model.sensor_type[sensor] == typ
            assert model.sensor_objid[sensor] == site


@pytest.mark.parametrize("seed", SEEDS)
def test_xml_is_byte_identical_for_equal_genomes(seed):
    a, b = genome_for(seed), genome_for(seed)
    assert a == b and to_xml(a, CFG) == to_xml(b, CFG)
    assert to_xml(genome_for(seed + 100), CFG) != to_xml(a, CFG)


def _lowest_point(model, data):
    zs = []
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        r, z = model.geom_size[g, 0], data.geom_xpos[g, 2]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            dz = abs(data.geom_xmat[g].reshape(3, 3)[2, 2]) * model.geom_size[g, 1]
            z -= dz
        zs.append(z - r)
    return min(zs)


@pytest.mark.parametrize("seed", SEEDS)
def test_geometry_matches_mujoco(seed):
    """Lowest point, centre of mass, hinge axes and contacts computed analytically = MuJoCo's."""
    genome = genome_for(seed)
    model = to_model(genome, CFG)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert _lowest_point(model, data) == pytest.approx(CFG.floor_clearance, abs=1e-9)
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso/0")
    com = data.subtree_com[root] - data.xpos[root]
    assert np.allclose(com, geometry.center_of_mass(genome), atol=1e-9)
    assert abs(com[1]) < 1e-9  # symmetric
    for limb in genome.limbs:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"limb/{limb.id}")
        frame = data.geom_xmat[g].reshape(3, 3)
        for h in limb.hinges:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"limb{h.axis}/{limb.id}")
            natural = frame[:, 0 if h.axis == "x" else 1]
            sign = -1.0 if h.axis == "x" and limb.twin is not None and limb.id > limb.twin else 1.0
            assert np.allclose(data.xaxis[j], sign * natural, atol=1e-9)
    assert data.ncon == 0  # standing clear of the floor: no contact but the filtered/excluded ones


def test_twins_move_as_mirror_images():
    """Q11: equal joint angles on both twins give mirrored poses (x axes of twins negated)."""
    limbs = [*pair_at_torso(0, theta=45, phi=135, hinges=XY),
             Limb(2, 0, "end", 90, 90, 0.2, XY, twin=3), Limb(3, 1, "end", 270, 90, 0.2, XY, twin=2)]
    genome = make(limbs)
    check_rules(genome, CFG)
    model = to_model(genome, CFG)
    data = mujoco.MjData(model)
    data.qpos[7:] = np.tile([0.3, -0.5], 4)  # limbx/0, limby/0, limbx/1, ... same per twin
    mujoco.mj_kinematics(model, data)
    for a, b in ((0, 1), (2, 3)):
        pa = data.xipos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"limb/{a}")]
        pb = data.xipos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"limb/{b}")]
        assert np.allclose(pa * [1, -1, 1], pb, atol=1e-9)
    assert not np.allclose(data.xipos[2], data.xipos[2] * [1, -1, 1])  # really moved off-plane


def _mujoco_overlaps(genome):
    spec = to_spec(genome, CFG)
    for exclude in list(spec.excludes):
        spec.delete(exclude)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return {tuple(sorted((name(model, mujoco.mjtObj.mjOBJ_GEOM, c.geom1),
                          name(model, mujoco.mjtObj.mjOBJ_GEOM, c.geom2))))
            for c in data.contact[:data.ncon]}


def test_analytic_intersection_test_agrees_with_mujoco_contacts():
    # overlapping siblings are rejected, and MuJoCo finds exactly the analytic overlaps
    genome = make([*pair_at_torso(0, theta=90, phi=135), *pair_at_torso(2, theta=90, phi=90)])
    with pytest.raises(GenomeError, match="intersects"):
        check_rules(genome, CFG)
    pairs = geometry.overlapping_pairs(genome)
    expected = {tuple(sorted((f"limb/{a}" if a is not None else "torso/0", f"limb/{b}")))
                for a, b in pairs}
    assert expected and _mujoco_overlaps(genome) == expected
    ok = make([*pair_at_torso(0, theta=90, phi=135), Limb(2, None, "torso", 0, 90, 0.3, XY)])
    check_rules(ok, CFG)
    assert _mujoco_overlaps(ok) == set()


def test_twins_sharing_a_pivot_get_an_exclude():
    genome = make([Limb(0, None, "torso", 0, 180, 0.3, XY),
                   Limb(1, 0, "end", 45, 135, 0.2, XY, twin=2),
                   Limb(2, 0, "end", 315, 135, 0.2, XY, twin=1)])
    check_rules(genome, CFG)
    xml = to_xml(genome, CFG)
    assert '<exclude name="limb/1:limb/2" body1="limb/1" body2="limb/2"/>' in xml
    assert _mujoco_overlaps(genome) == {("limb/1", "limb/2")}

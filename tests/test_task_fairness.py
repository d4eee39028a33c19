"""Bodies brought as MJCF judged like darlei's own: the fall threshold of a body spawned in the
air, limbs that touch their parent at rest, the filterparent switch, and the floor friction."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
import torch

from darlei import config as cfg
from darlei.config import MorphologyConfig, TaskConfig
from darlei.errors import ConfigError, ModelError
from darlei.tasks.body import ParentContactWarning, load_body, load_task_body, quadruped_xml
from darlei.tasks.locomotion import LocomotionTask

DT = 1 / 240
_LEG = """<body pos="{x} {y} 0"><joint name="h{i}" axis="0 0 1" range="-30 30"/>
  <geom type="capsule" fromto="0 0 0 {dx} {dy} 0" size="0.04"/></body>"""
LOW = ("<mujoco><worldbody><body name='torso' pos='0 0 0.35'><freejoint/><geom size='0.1'/>"
       + "".join(_LEG.format(i=i, x=0.1 * dx, y=0.1 * dy, dx=0.25 * dx, dy=0.25 * dy)
                 for i, (dx, dy) in enumerate([(1, 0), (-1, 0), (0, 1), (0, -1)]))
       + "</body></worldbody><actuator>"
       + "".join(f"<motor joint='h{i}' gear='30'/>" for i in range(4))
       + "</actuator></mujoco>")
"""A low creature (legs level with the torso's centre) spawned 0.2 m in the air: its lowest point
starts 0.25 m above the floor and it settles with its torso on the floor, below half of 0.35 m."""

OVERLAP = """<mujoco><option><flag filterparent="disable"/></option><worldbody>
  <body name="torso" pos="0 0 0.4"><freejoint/><geom size="0.1"/>
    <body name="thigh"><joint name="hip" axis="0 1 0" range="-30 30"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 -0.2" size="0.04"/>
      <body name="shin" pos="0.2 0 -0.2"><joint name="knee" axis="0 1 0" range="-30 30"/>
        <geom type="capsule" fromto="-0.05 0 0.05 0 0 -0.1" size="0.04"/></body></body>
  </body></worldbody>
  <actuator><motor joint="hip" gear="50"/><motor joint="knee" gear="50"/></actuator></mujoco>"""
"""filterparent disabled, as in DERL's saved files; the thigh starts inside the torso and the
shin's capsule inside the thigh's."""


def genome_xml(seed: int = 3) -> str:
    from darlei.morphology import mjcf
    from darlei.morphology.sample import sample_genome
    from darlei.seeding import rng

    morphology = MorphologyConfig()
    return mjcf.to_xml(sample_genome(morphology, rng(seed, "fairness"), "g0"), morphology)


def raised(xml: str, dz: float = 0.2) -> str:
    """The MJCF with its root body dz higher, as DERL's generator spawns its creatures."""
    spec = mujoco.MjSpec.from_string(xml)
    root = spec.bodies[1]
    root.pos = [root.pos[0], root.pos[1], root.pos[2] + dz]
    return spec.to_xml()


def parent_child_contacts(spec: mujoco.MjSpec) -> int:
    """data.ncon between a body and its parent (world excluded) after mj_forward at qpos0."""
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body, parent = model.geom_bodyid, model.body_parentid
    pairs = [(body[c.geom1], body[c.geom2]) for c in data.contact[:data.ncon]]
    return sum(1 for a, b in pairs if 0 not in (a, b) and (parent[a] == b or parent[b] == a))


def zero_action_run(xml: str, steps: int, n: int = 4) -> tuple[LocomotionTask, bool, float]:
    """(task, whether any env fell, lowest torso height seen) over `steps` zero-action steps."""
    task = LocomotionTask(xml, TaskConfig(num_envs=n), seed=0)
    obs = task.reset()
    zero = torch.zeros(n, task.act_dim)
    fell, lowest = False, float(obs[:, 0].min())
    for _ in range(steps):
        obs, _, term, _, _ = task.step(zero)
        fell |= bool(term.any())
        lowest = min(lowest, float(obs[:, 0].min()))
    return task, fell, lowest


def test_body_spawned_in_the_air_takes_the_settled_height():
    body = load_body(LOW, DT)
    assert body.start_gap == pytest.approx(0.25)
    assert body.fall_reference == "settled"
    assert body.settled_height == pytest.approx(0.1, abs=0.005)  # torso resting on the floor
    assert body.reference_height == body.settled_height < 0.5 * body.init_height
    task, fell, lowest = zero_action_run(LOW, 120)
    assert task.termination_height == pytest.approx(0.5 * body.settled_height)
    assert lowest < 0.5 * body.init_height  # the paper's rule would have ended every episode
    assert not fell


def test_darlei_genome_spawned_like_derls_files_does_not_fall_at_rest():
    body = load_body(raised(genome_xml()), DT)
    assert body.fall_reference == "settled" and body.start_gap == pytest.approx(0.25)
    assert body.settled_height < 0.5 * body.init_height
    task, fell, lowest = zero_action_run(raised(genome_xml()), 200)
    assert lowest < 0.5 * body.init_height and not fell
    assert task.termination_height == pytest.approx(0.5 * body.settled_height)


@pytest.mark.parametrize("source", ["genome", "quadruped"])
def test_darlei_bodies_keep_the_papers_rule(source):
    xml = genome_xml() if source == "genome" else quadruped_xml()
    body = load_body(xml, DT)
    assert body.start_gap == pytest.approx(0.05)  # darlei places its bodies 5 cm above the floor
    assert body.fall_reference == "initial" and body.reference_height == body.init_height
    assert 0.0 < body.settled_height <= body.init_height  # measured and recorded all the same
    task = LocomotionTask(xml, TaskConfig(num_envs=1), seed=0)
    assert task.termination_height == pytest.approx(0.5 * body.init_height)


def test_fall_reference_can_be_chosen():
    assert load_body(LOW, DT, fall_reference="initial").reference_height == pytest.approx(0.35)
    body = load_body(genome_xml(), DT, fall_reference="settled")
    assert body.fall_reference == "settled" and body.reference_height == body.settled_height
    with pytest.raises(ConfigError, match="task.fall_reference must be one of"):
        load_body(LOW, DT, fall_reference="standing")


def _collide(xml: str, value: int) -> str:
    return xml.replace("<geom ", f"<geom contype='{value}' conaffinity='{value}' ")


@pytest.mark.parametrize(("xml", "message"), [
    (_collide(LOW, 0), "falls through the floor"),
    (LOW.replace("<mujoco>", "<mujoco><option gravity='0 0 9.81'/>"), "flies off"),
    (LOW.replace("<mujoco>", "<mujoco><option gravity='0 0 0'/>"), "stays in the air"),
])
def test_a_body_that_does_not_settle_is_a_model_error(xml, message):
    with pytest.raises(ModelError, match=f"^the body does not settle.*{message}") as err:
        load_body(xml, DT)
    assert "\n" not in str(err.value)
    # the paper's rule does not need the settled height: the body loads, without one
    assert np.isnan(load_body(xml, DT, fall_reference="initial").settled_height)


def test_parent_overlap_at_rest_warns_and_filter_parent_removes_it():
    with pytest.warns(ParentContactWarning, match=r"contacts between limbs and their parent at "
                      r"rest .*task\.filter_parent=on"):
        body = load_body(OVERLAP, DT)
    assert body.parent_contacts == parent_child_contacts(body.spec) >= 2  # torso-thigh, thigh-shin
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        filtered = load_body(OVERLAP, DT, filter_parent="on")
        default_flag = load_body(OVERLAP.replace('<flag filterparent="disable"/>', ""), DT)
    assert filtered.parent_contacts == parent_child_contacts(filtered.spec) == 0
    assert default_flag.parent_contacts == 0  # MuJoCo filters them unless the file says not to
    assert not filtered.spec.compile().opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_darlei_genomes_do_not_warn_unless_filterparent_is_turned_off(seed):
    xml = genome_xml(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_body(xml, DT).parent_contacts == 0
    # DERL's saved files: the same limbs, filterparent disabled: every limb touches its parent
    with pytest.warns(ParentContactWarning):
        off = load_body(xml, DT, filter_parent="off")
    assert off.parent_contacts == parent_child_contacts(off.spec) > 0


def test_floor_friction():
    xml = genome_xml()
    floor = mujoco.MjModel.from_xml_string(xml).geom("floor")
    kept = load_body(xml, DT).spec.compile()
    np.testing.assert_array_equal(kept.geom("floor").friction, floor.friction)  # 0: the file's
    assert kept.geom("floor").friction[0] == pytest.approx(0.7)
    model = load_body(xml, DT, floor_friction=1.0).spec.compile()
    np.testing.assert_allclose(model.geom("floor").friction, [1.0, *floor.friction[1:]])
    creature = model.geom_bodyid > 0
    np.testing.assert_array_equal(model.geom_friction[creature], kept.geom_friction[creature])
    added = load_body(LOW, DT, floor_friction=1.25).spec.compile()  # the floor the task adds
    assert added.geom("floor").friction[0] == pytest.approx(1.25)
    with pytest.raises(ConfigError, match="task.floor_friction must be >= 0"):
        load_body(xml, DT, floor_friction=-1.0)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("fall_reference", "setled", "did you mean 'settled'"),
    ("filter_parent", "yes", "task.filter_parent must be one of model, on, off"),
    ("floor_friction", -0.5, "task.floor_friction must be >= 0"),
])
def test_config_checks(field, value, message):
    with pytest.raises(ConfigError, match=message):
        TaskConfig(**{field: value})


def test_paper_preset_collides_on_darleis_ground_and_the_others_are_unchanged():
    paper = cfg.preset("paper").task
    assert paper.collisions is True and paper.floor_friction == 1.0
    xml = genome_xml()
    raw = mujoco.MjModel.from_xml_string(xml)
    for name in ("smoke", "demo"):
        task = cfg.preset(name).task
        assert (task.collisions, task.floor_friction) == (False, 0.0)
        assert (task.fall_reference, task.filter_parent) == ("auto", "model")
        model = load_task_body(xml, task).spec.compile()
        np.testing.assert_array_equal(model.geom_friction[:raw.ngeom], raw.geom_friction)
        assert model.opt.disableflags == raw.opt.disableflags
    model = load_task_body(xml, paper).spec.compile()
    assert model.geom("floor").friction[0] == 1.0

"""Bring your own body: what the task adds to an MJCF, and clear errors for ones it cannot use."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from darlei.errors import ConfigError, ModelError
from darlei.tasks.body import load_body, quadruped_xml

LEGGED = """<mujoco><worldbody><body name="t" pos="0 0 0.4"><freejoint/><geom size="0.1"/>
  <body><joint name="h" axis="0 1 0" range="-30 30"/>
    <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04"/></body>
  </body></worldbody><actuator><motor joint="h" gear="50"/></actuator></mujoco>"""


def test_adds_feet_sensors_floor_and_timestep():
    body = load_body(LEGGED, 0.002)
    model = body.spec.compile()
    assert body.root == "t" and body.init_height == pytest.approx(0.4)
    (foot,) = body.feet
    site = model.site(f"{foot}/foot")
    assert model.site_bodyid[site.id] == model.body(foot).id  # on the foot, at its frame origin
    np.testing.assert_allclose(model.site_pos[site.id], 0.0)
    assert model.sensor(f"{foot}/force").dim[0] == 3 and model.sensor(f"{foot}/torque").dim[0] == 3
    assert model.geom("floor").type[0] == 0  # mjGEOM_PLANE
    assert model.opt.timestep == 0.002


def test_friction_cone_option():
    pyramidal, elliptic = mujoco.mjtCone.mjCONE_PYRAMIDAL, mujoco.mjtCone.mjCONE_ELLIPTIC
    assert load_body(LEGGED, 0.002).spec.compile().opt.cone == pyramidal  # the file's (default)
    assert load_body(LEGGED, 0.002, "elliptic").spec.compile().opt.cone == elliptic
    in_file = LEGGED.replace("<mujoco>", '<mujoco><option cone="elliptic"/>')
    assert load_body(in_file, 0.002).spec.compile().opt.cone == elliptic
    assert load_body(in_file, 0.002, "pyramidal").spec.compile().opt.cone == pyramidal
    with pytest.raises(ConfigError, match="friction_cone"):
        load_body(LEGGED, 0.002, "round")


def test_keeps_what_the_file_already_has():
    body = load_body(quadruped_xml(), 1 / 240)
    model = body.spec.compile()
    assert body.feet == ("shin_fl", "shin_fr", "shin_bl", "shin_br")
    assert model.nsensor == 8 and model.ngeom == 10  # no second floor, no duplicate sensors


@pytest.mark.parametrize(("xml", "message"), [
    ("<mujoco><worldbody><body pos='0 0 1'><geom size='0.1'/>"
     "<body><joint/><geom size='.1'/></body></body></worldbody></mujoco>", "no free-jointed root"),
    ("<mujoco><worldbody><body pos='0 0 1'><freejoint/><geom size='0.1'/>"
     "<body><joint/><geom size='.1'/></body></body></worldbody></mujoco>", "no actuators"),
    ("<mujoco><worldbody><body", "does not parse"),
    ("<mujoco><worldbody><body pos='0 0 1'><freejoint/><geom size='0.1'/></body></worldbody>"
     "<actuator><motor joint='nope'/></actuator></mujoco>", "does not compile"),
    ("<mujoco><worldbody><body pos='0 0 1'><freejoint/><geom size='0.1'/></body>"
     "<body pos='1 0 1'><freejoint/><geom size='0.1'/></body></worldbody></mujoco>",
     "2 free-jointed root bodies"),
    ("<mujoco><worldbody><body pos='0 0 1'><freejoint/><geom size='0.1'/><body>"
     "<joint name='j'/><geom size='.1'/></body></body></worldbody><actuator>"
     "<motor joint='j'/></actuator><sensor><accelerometer name='x/force' site='s'/></sensor>"
     "</mujoco>", "does not compile"),
    ("<mujoco><worldbody><body pos='0 0 1'><freejoint/><geom size='0.1'/><body>"
     "<joint name='b' type='ball'/><geom size='.1'/></body><body><joint name='h'/>"
     "<geom size='.1'/></body></body></worldbody><actuator><motor joint='h'/></actuator>"
     "</mujoco>", "ball joint"),
])
def test_model_errors(xml, message):
    with pytest.raises(ModelError, match=message):
        load_body(xml, 0.004)

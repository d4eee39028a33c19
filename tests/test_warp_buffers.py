"""Per-creature contact and constraint buffer sizes (darlei.sim.warp_buffers; no Warp needed)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytest

from darlei.sim.warp_buffers import choose_sizes, geometric_bounds, probe_counts

QUADRUPED = Path(__file__).parents[1] / "darlei" / "assets" / "quadruped.xml"


def _model(bodies: str, option: str = "") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(f"""
<mujoco><option {option}/><worldbody><geom name="floor" type="plane" size="1 1 0.1"/>
{bodies}</worldbody></mujoco>""")


def test_sphere_on_plane_makes_one_contact_of_four_pyramid_rows():
    m = _model('<body pos="0 0 1"><freejoint/><geom type="sphere" size="0.1"/></body>')
    assert geometric_bounds(m) == (1, 4)


def test_elliptic_cone_and_condim_change_rows():
    body = '<body pos="0 0 1"><freejoint/><geom type="capsule" size="0.1 0.2" condim="6"/></body>'
    assert geometric_bounds(_model(body, 'cone="elliptic"')) == (2, 12)
    assert geometric_bounds(_model(body)) == (2, 20)


def test_parent_child_and_same_body_pairs_are_filtered_but_others_count():
    chain = """<body pos="0 0 1"><freejoint/><geom type="sphere" size="0.1"/>
      <geom type="sphere" size="0.1" pos="0.3 0 0"/>
      <body pos="0 0 -0.3"><joint type="hinge" limited="true" range="-1 1"/>
        <geom type="capsule" size="0.05 0.1"/>
        <body pos="0 0 -0.3"><joint type="hinge"/><geom type="capsule" size="0.05 0.1"/></body>
      </body></body>"""
    m = _model(chain)
    # floor: 2 spheres x1 + 2 capsules x2; the two torso spheres share a body and the torso and
    # thigh are parent and child; torso spheres vs shin: 2 x1; thigh-shin filtered (parent)
    contacts, rows = geometric_bounds(m)
    assert contacts == 2 + 4 + 2
    assert rows == 4 * contacts + 1  # one limited hinge


def test_disabled_contacts_give_no_pairs():
    m = _model('<body pos="0 0 1"><freejoint/><geom type="sphere" size="0.1" contype="0" '
               'conaffinity="0"/></body>')
    assert geometric_bounds(m) == (1, 1)  # floors of 1 keep the buffers non-empty


def test_probe_sees_contacts_and_sizes_stay_within_bounds():
    m = mujoco.MjModel.from_xml_path(str(QUADRUPED))
    ncon, nefc = probe_counts(m, episodes=1, steps=200)
    assert ncon >= 2 and nefc >= 4 * 2  # it falls onto its feet within 200 steps
    sizes = choose_sizes(m)
    assert sizes.measured_ncon <= sizes.nconmax <= sizes.contact_bound
    assert sizes.measured_nefc <= sizes.njmax <= sizes.row_bound
    assert choose_sizes(m) == sizes  # deterministic for a model


@pytest.mark.parametrize("margin", [1.0, 3.0])
def test_margin_scales_the_measured_counts(margin):
    m = mujoco.MjModel.from_xml_path(str(QUADRUPED))
    sizes = choose_sizes(m, margin=margin)
    assert sizes.nconmax >= min(sizes.contact_bound, margin * sizes.measured_ncon)

"""The MuJoCo Warp backend against the CPU backend (on Warp's CPU device here).

The first run compiles MuJoCo Warp's kernels (~25-45 s on one core); later runs load them from
the disk cache ($DARLEI_WARP_CACHE, by default ~/.cache/darlei/warp). The creatures are compared
with elliptic friction cones: with pyramidal cones MuJoCo C 4.0 and MuJoCo Warp 4.0 orient the
tangent frame of plane contacts differently, so the pyramids differ and trajectories part at the
first contact (docs/warp.md).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

pytest.importorskip("mujoco_warp", reason="mujoco_warp is not installed: pip install 'darlei[warp]'")

from darlei import seeding  # noqa: E402
from darlei.config import MorphologyConfig  # noqa: E402
from darlei.sim.mujoco_cpu import CpuPhysics  # noqa: E402
from darlei.sim.mujoco_warp import WarpPhysics  # noqa: E402
from darlei.sim.warp_buffers import BufferSizes  # noqa: E402
from darlei.tasks.body import load_body  # noqa: E402
from tests.worlds_support import task_cfg

# slow as well: the first test compiles MuJoCo Warp's kernels (about a minute on the CPU) and
# the module takes about 150 s, a quarter of the default run
pytestmark = [pytest.mark.warp, pytest.mark.slow]

DT = 1.0 / 240.0
TRIPOD = """
<mujoco model="warp_tripod">
  <!-- elliptic cones: the backends agree on them (see the module docstring) -->
  <option cone="elliptic"/>
  <default>
    <joint type="hinge" damping="0.5" armature="0.5" limited="true" range="-45 45"/>
    <geom type="capsule" size="0.035" density="700" friction="0.8 0.1 0.1"/>
    <motor ctrlrange="-1 1" ctrllimited="true" gear="60"/>
  </default>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.1"/>
    <body name="torso" pos="0 0 0.3">
      <freejoint name="root"/>
      <geom type="sphere" size="0.09"/>
      <site name="imu"/>
      <body name="thigh_a" pos="0.08 0 0">
        <joint name="hip_a" axis="0 1 0"/>
        <geom fromto="0 0 0 0.15 0 -0.05"/>
        <body name="shin_a" pos="0.15 0 -0.05">
          <joint name="knee_a" axis="0 1 0" range="-60 20"/>
          <geom fromto="0 0 0 -0.05 0 -0.2"/>
        </body>
      </body>
      <body name="thigh_b" pos="-0.04 0.07 0">
        <joint name="hip_b" axis="0.87 0.5 0"/>
        <geom fromto="0 0 0 -0.075 0.13 -0.05"/>
        <body name="shin_b" pos="-0.075 0.13 -0.05">
          <joint name="knee_b" axis="0.87 0.5 0" range="-60 20"/>
          <geom fromto="0 0 0 0.025 -0.043 -0.2"/>
        </body>
      </body>
      <body name="thigh_c" pos="-0.04 -0.07 0">
        <joint name="hip_c" axis="-0.87 0.5 0"/>
        <geom fromto="0 0 0 -0.075 -0.13 -0.05"/>
        <body name="shin_c" pos="-0.075 -0.13 -0.05">
          <joint name="knee_c" axis="-0.87 0.5 0" range="-60 20"/>
          <geom fromto="0 0 0 0.025 0.043 -0.2"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip_a"/> <motor joint="knee_a"/> <motor joint="hip_b"/>
    <motor joint="knee_b"/> <motor joint="hip_c"/> <motor joint="knee_c"/>
  </actuator>
  <sensor>
    <accelerometer name="imu_acc" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <velocimeter name="imu_vel" site="imu"/>
    <framepos name="imu_pos" objtype="site" objname="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <jointpos name="knee_a_pos" joint="knee_a"/>
  </sensor>
</mujoco>
"""
QUADRUPED = (Path(__file__).parents[1] / "darlei" / "assets" / "quadruped.xml").read_text()


def _unimal_xml() -> str:
    from darlei.morphology.mjcf import to_xml
    from darlei.morphology.sample import sample_genome

    cfg = MorphologyConfig()
    return to_xml(sample_genome(cfg, seeding.rng(3, "warp-test"), "w3"), cfg)


CREATURES = {"tripod": lambda: TRIPOD, "quadruped": lambda: QUADRUPED, "unimal": _unimal_xml}


def _model(xml: str) -> mujoco.MjModel:
    model = load_body(xml, DT).spec.compile()
    model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    return model


def _start(model: mujoco.MjModel, n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    gen = seeding.rng(seed, "warp-start")
    qpos = np.tile(model.qpos0, (n, 1))
    hinge = model.jnt_qposadr[model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE]
    qpos[:, hinge] += gen.uniform(-0.3, 0.3, (n, hinge.size))
    qvel = gen.uniform(-0.2, 0.2, (n, model.nv))
    return torch.from_numpy(qpos), torch.from_numpy(qvel)


def _pair(model: mujoco.MjModel, n: int, **kw) -> tuple[CpuPhysics, WarpPhysics]:
    return CpuPhysics(model, n, nthread=1), WarpPhysics(model, n, device="cpu", **kw)


def _fields(p) -> dict[str, torch.Tensor]:
    return {name: getattr(p, name).double().clone()
            for name in ("qpos", "qvel", "sensordata", "xpos", "xquat")}


def _diff(cpu, warp) -> dict[str, float]:
    a, b = _fields(cpu), _fields(warp)
    return {k: float((a[k] - b[k]).abs().max()) for k in a}


# Tolerances after 30 control steps in float32 (Warp) against float64 (C): the differences seen
# are ~1e-5 in qpos and ~0.1 N in foot forces of hundreds of newtons. A contact whose distance
# is within float32 rounding of zero can start one substep apart on the two backends, after which
# the worlds part (the tripod with control seed 1 does this once in 90 touchdowns); the seed
# below is one without such an event, so a real difference in the physics still shows.
TOL = {"qpos": 1e-3, "qvel": 2e-2, "sensordata": 1.0, "xpos": 1e-3, "xquat": 1e-3}
CTRL_SEED = 2


@pytest.mark.parametrize("creature", sorted(CREATURES))
def test_trajectories_match_cpu(creature):
    model = _model(CREATURES[creature]())
    n = 3
    cpu, warp = _pair(model, n)
    ids = torch.arange(n)
    qpos, qvel = _start(model, n, 0)
    cpu.set_state(ids, qpos, qvel)
    warp.set_state(ids, qpos, qvel)
    assert max(_diff(cpu, warp).values()) < 1e-3
    gen = seeding.rng(CTRL_SEED, "warp-ctrl")
    worst = dict.fromkeys(TOL, 0.0)
    for _ in range(30):
        ctrl = torch.from_numpy(gen.uniform(-1, 1, (n, model.nu)))
        cpu.ctrl[:] = ctrl
        warp.ctrl[:] = ctrl.float()
        bad_c, bad_w = cpu.step(4).clone(), warp.step(4)
        assert not bad_c.any() and not bad_w.any()
        for k, v in _diff(cpu, warp).items():
            worst[k] = max(worst[k], v)
    assert all(worst[k] < TOL[k] for k in TOL), worst
    assert warp.enlargements == 0
    assert warp.sensordata.abs().max() > 1.0  # the feet touched the floor: forces were compared
    for p in (cpu, warp):
        p.close()


def test_subset_reset_matches_cpu_and_leaves_others_alone():
    model = _model(TRIPOD)
    n = 4
    cpu, warp = _pair(model, n)
    gen = seeding.rng(2, "warp-ctrl")
    for _ in range(10):
        ctrl = torch.from_numpy(gen.uniform(-1, 1, (n, model.nu)))
        cpu.ctrl[:] = ctrl
        warp.ctrl[:] = ctrl.float()
        cpu.step(4)
        warp.step(4)
    before = _fields(warp)
    ids = torch.tensor([1, 3])
    qpos, qvel = _start(model, 2, 5)
    cpu.set_state(ids, qpos, qvel)
    warp.set_state(ids, qpos, qvel)
    after = _fields(warp)
    keep = torch.tensor([0, 2])
    for k in before:
        assert torch.equal(before[k][keep], after[k][keep]), k
    a, b = _fields(cpu), after
    for k in a:
        assert float((a[k][ids] - b[k][ids]).abs().max()) < 1e-3, k
    assert torch.equal(warp.ctrl[ids], torch.zeros(2, model.nu))
    assert torch.count_nonzero(warp.ctrl[keep]) > 0


def test_unstable_worlds_are_flagged_on_the_device():
    model = _model(TRIPOD)
    warp = WarpPhysics(model, 3, device="cpu", max_velocity=50.0)
    qpos, qvel = _start(model, 3, 0)
    qvel[1, 0] = 1e4
    qpos[2, 7] = float("nan")
    warp.set_state(torch.arange(3), qpos, qvel)
    bad = warp.step(2)
    assert bad.dtype == torch.bool and bad.tolist() == [False, True, True]
    q, v = _start(model, 2, 1)
    warp.set_state(torch.tensor([1, 2]), q, v)
    assert not warp.step(2).any()


def test_overflowing_buffers_grow_and_the_step_reruns_without_dropping_contacts():
    model = _model(TRIPOD)
    tiny = BufferSizes(nconmax=1, njmax=2, contact_bound=1, row_bound=2, measured_ncon=0,
                       measured_nefc=0)
    n = 3
    cpu = CpuPhysics(model, n, nthread=1)
    warp = WarpPhysics(model, n, device="cpu", sizes=tiny)
    views = (warp.qpos, warp.ctrl)
    ids = torch.arange(n)
    qpos, qvel = _start(model, n, 0)
    cpu.set_state(ids, qpos, qvel)
    warp.set_state(ids, qpos, qvel)  # already overflows: the reset pass grows and reruns
    gen = seeding.rng(CTRL_SEED, "warp-ctrl")
    worst = 0.0
    for _ in range(20):
        ctrl = torch.from_numpy(gen.uniform(-1, 1, (n, model.nu)))
        cpu.ctrl[:] = ctrl
        views[1][:] = ctrl.float()  # a view taken before the resizes still drives the worlds
        cpu.step(4)
        assert not warp.step(4).any()  # an overflow is never reported as instability
        worst = max(worst, float((cpu.qpos - views[0].double()).abs().max()))
    assert warp.enlargements >= 2 and warp.nconmax > 1 and warp.njmax > 2
    assert views[0].data_ptr() == warp.qpos.data_ptr()
    assert worst < TOL["qpos"]  # the same physics as with ample buffers: nothing was dropped


def test_first_step_time_is_recorded():
    warp = WarpPhysics(_model(TRIPOD), 2, device="cpu")
    assert warp.first_step_s is None
    warp.step(1)
    assert warp.first_step_s is not None and warp.first_step_s > 0


def test_task_observations_and_rewards_agree():
    from darlei.tasks.locomotion import LocomotionTask

    base = task_cfg(num_envs=4, nthread=1, episode_length=50)
    tasks = [LocomotionTask(TRIPOD, dataclasses.replace(base, backend=b), seed=7)
             for b in ("cpu", "warp")]
    obs = [t.reset() for t in tasks]
    assert torch.allclose(obs[0], obs[1], atol=1e-3)
    gen = seeding.rng(4, "warp-task")
    for _ in range(20):
        act = torch.from_numpy(gen.uniform(-1, 1, (4, tasks[0].act_dim))).float()
        out = [t.step(act) for t in tasks]
        (o0, r0, te0, tr0, _), (o1, r1, te1, tr1, _) = out
        assert torch.equal(te0, te1) and torch.equal(tr0, tr1)
        assert torch.allclose(r0, r1, atol=2e-2), (r0, r1)
        assert torch.allclose(o0, o1, atol=5e-2), (o0 - o1).abs().max()
    for t in tasks:
        t.close()


def test_kernel_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    from darlei.sim.mujoco_warp import CACHE_ENV, kernel_cache_dir

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "k"))
    assert kernel_cache_dir() == tmp_path / "k"
    monkeypatch.delenv(CACHE_ENV)
    assert kernel_cache_dir() == Path.home() / ".cache" / "darlei" / "warp"


@pytest.mark.parametrize("world", ["variable", "manipulation", "patrol", "point_nav", "obstacle",
                                   "incline", "push_box_incline", "exploration", "escape_bowl",
                                   "manipulate_ball"])
def test_every_world_steps_on_warp_as_on_the_cpu(world):
    """Hfields, walls, free boxes and balls, the pitched floor: each world's model runs on MuJoCo
    Warp, with the CPU backend's terminations and nearly its states (elliptic cones; the contact
    forces on hfields differ: docs/worlds.md)."""
    from darlei.tasks.body import quadruped_xml
    from darlei.tasks.locomotion import LocomotionTask

    base = task_cfg(num_envs=4, nthread=1, episode_length=50, world=world, terrain_instances=2,
                      friction_cone="elliptic")
    tasks = [LocomotionTask(quadruped_xml(), dataclasses.replace(base, backend=b), seed=7)
             for b in ("cpu", "warp")]
    obs = [t.reset() for t in tasks]
    torch.testing.assert_close(obs[0], obs[1], atol=1e-3, rtol=0)
    gen = seeding.rng(4, "warp-world")
    for _ in range(20):
        act = torch.from_numpy(gen.uniform(-1, 1, (4, tasks[0].act_dim))).float()
        (_, _, te0, tr0, _), (_, _, te1, tr1, _) = [t.step(act) for t in tasks]
        assert torch.equal(te0, te1) and torch.equal(tr0, tr1)
        torch.testing.assert_close(tasks[0]._qpos[:, :3], tasks[1]._qpos[:, :3], atol=1e-2,
                                   rtol=0)
    for t in tasks:
        t.close()

"""The CPU batched-physics backend: live tensors, subset state writes, unstable worlds."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from darlei.errors import ConfigError
from darlei.sim import make_physics, resolve_backend
from darlei.sim.base import BatchedPhysics
from darlei.sim.mujoco_cpu import CpuPhysics
from darlei.tasks.body import load_body, quadruped_xml


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_body(quadruped_xml(), 1 / 240).spec.compile()


def test_protocol_shapes_and_zero_copy(model):
    p = make_physics(model, 6, backend="cpu", nthread=2)
    assert isinstance(p, BatchedPhysics) and isinstance(p, CpuPhysics)
    assert p.qpos.shape == (6, model.nq) and p.qvel.shape == (6, model.nv)
    assert p.ctrl.shape == (6, model.nu) and p.sensordata.shape == (6, model.nsensordata)
    assert p.xpos.shape == (6, model.nbody, 3) and p.xquat.shape == (6, model.nbody, 4)
    p.ctrl[2] = 0.5
    assert np.all(p.batch.bind("ctrl")[2] == 0.5) and np.all(p.batch.bind("ctrl")[1] == 0.0)
    q_before = p.qpos.clone()
    bad = p.step(4)
    assert bad.dtype == torch.bool and bad.shape == (6,) and not bad.any()
    assert not torch.equal(p.qpos, q_before)  # the tensor is the live state, not a copy
    # the driven world moved differently from an undriven one
    assert not torch.allclose(p.qpos[2], p.qpos[1])
    # xpos of the root equals its qpos (velocity stage computed at the new state)
    torch.testing.assert_close(p.xpos[:, 1], p.qpos[:, 0:3])


@pytest.mark.parametrize("current", [True, False])
def test_set_state_touches_only_ids(model, current):
    p = CpuPhysics(model, 4, nthread=1, current_outputs=current)
    p.ctrl[:] = 0.3
    p.step(2)
    q, v = p.qpos.clone(), p.qvel.clone()
    new_q = torch.as_tensor(model.qpos0, dtype=torch.float64).repeat(2, 1)
    new_q[:, 2] = 0.5
    p.set_state(torch.tensor([1, 3]), new_q, torch.zeros(2, model.nv, dtype=torch.float64))
    assert torch.equal(p.qpos[[0, 2]], q[[0, 2]]) and torch.equal(p.qvel[[0, 2]], v[[0, 2]])
    assert torch.all(p.qpos[[1, 3], 2] == 0.5) and torch.all(p.qvel[[1, 3]] == 0)
    assert torch.all(p.ctrl[[1, 3]] == 0) and torch.all(p.ctrl[[0, 2]] == 0.3)
    torch.testing.assert_close(p.xpos[[1, 3], 1, 2], torch.full((2,), 0.5, dtype=torch.float64))


@pytest.mark.parametrize("current", [True, False])
def test_unstable_worlds_are_flagged(model, current):
    p = CpuPhysics(model, 5, nthread=2, max_velocity=100.0, current_outputs=current)
    p.qvel[1, 0] = 1e12   # MuJoCo resets this world itself and warns
    p.qvel[3, 6] = float("nan")
    p.qvel[4, 2] = 500.0  # finite but above the limit (flies up, gravity barely slows it)
    bad = p.step(4).clone()
    assert bad.tolist() == [False, True, False, True, True]
    ids = torch.tensor([1, 3, 4])
    p.set_state(ids, torch.as_tensor(model.qpos0).repeat(3, 1),
                torch.zeros(3, model.nv, dtype=torch.float64))
    assert not p.step(4).any()


def test_results_do_not_depend_on_threads(model):
    runs = []
    for nthread in (1, 2):
        p = CpuPhysics(model, 8, nthread=nthread)
        gen = torch.Generator().manual_seed(0)
        for _ in range(5):
            p.ctrl[:] = torch.rand(8, model.nu, generator=gen, dtype=torch.float64) * 2 - 1
            p.step(4)
        runs.append(p.qpos.clone())
    assert torch.equal(runs[0], runs[1])


def test_lagged_outputs_mode(model):
    """current_outputs=False: qpos current, xpos one substep behind, as MjData after mj_step."""
    p = CpuPhysics(model, 2, nthread=1, current_outputs=False)
    assert p.xpos.shape == (2, model.nbody, 3)  # bound on first use, before the step
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    p.ctrl[:] = 0.7
    data.ctrl[:] = 0.7
    p.step(3)
    mujoco.mj_step(model, data, nstep=3)
    np.testing.assert_array_equal(p.qpos[0].numpy(), data.qpos)
    np.testing.assert_array_equal(p.xpos[0].numpy(), data.xpos)
    np.testing.assert_array_equal(p.sensordata[1].numpy(), data.sensordata)
    assert not np.allclose(data.xpos[1], data.qpos[0:3])  # lagging, like MjData


def test_backend_resolution():
    assert resolve_backend("cpu") == "cpu"
    if not torch.cuda.is_available():
        assert resolve_backend("auto") == "cpu"
    with pytest.raises(ConfigError, match="unknown physics backend"):
        resolve_backend("gpu")

"""Each reward term on hand-made inputs, and the progress term against real motion."""

from __future__ import annotations

import pytest
import torch

from darlei.config import TaskConfig
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.tasks.reward import reward_terms, total_reward

CFG = TaskConfig()


def terms(progress=0.0, up=1.0, heading=1.0, actions=(0.0, 0.0), jvel=(0.0, 0.0),
          jpos=(0.0, 0.0), cfg=CFG):
    t = lambda x: torch.tensor([x], dtype=torch.float64)  # noqa: E731
    return reward_terms(t(progress), t(up), t(heading), torch.tensor([actions]).double(),
                        torch.tensor([jvel]).double(), torch.tensor([jpos]).double(), cfg)


def test_progress_alive_up():
    r = terms(progress=1.5)
    assert r["progress"].item() == 1.5 and r["alive"].item() == 0.5
    assert terms(progress=1.5, cfg=TaskConfig(progress_weight=2.0))["progress"].item() == 3.0
    assert r["up"].item() == pytest.approx(0.1)
    assert terms(up=0.93)["up"].item() == 0.0 and terms(up=0.94)["up"].item() == pytest.approx(0.1)


def test_heading_is_piecewise():
    assert terms(heading=0.9)["heading"].item() == pytest.approx(0.5)
    assert terms(heading=0.4)["heading"].item() == pytest.approx(0.5 * 0.4 / 0.8)
    assert terms(heading=-0.8)["heading"].item() == pytest.approx(-0.5)


def test_costs():
    r = terms(actions=(0.5, -1.0), jvel=(2.0, 0.5))
    assert r["action"].item() == pytest.approx(-0.005 * (0.25 + 1.0))
    assert r["energy"].item() == pytest.approx(-0.05 * (1.0 + 0.5))
    # joint-limit cost counts joints past the threshold at either end of their range
    assert terms(jpos=(0.995, -0.999))["joint_limit"].item() == pytest.approx(-0.2)
    assert terms(jpos=(0.98, -0.5))["joint_limit"].item() == 0.0


def test_total_and_death_cost():
    r = terms(progress=1.0, actions=(1.0, 0.0))
    total = total_reward(r, torch.tensor([False]), CFG)
    assert total.item() == pytest.approx(1.0 + 0.5 + 0.1 + 0.5 - 0.005)
    assert total_reward(r, torch.tensor([True]), CFG).item() == CFG.death_cost


def test_progress_is_speed_towards_the_target():
    cfg = TaskConfig(num_envs=3, target_distance=50.0)
    task = LocomotionTask(quadruped_xml(), cfg, seed=0)
    task.reset()
    before = task._qpos[:, 0:2].clone()
    gen = torch.Generator().manual_seed(0)
    _, reward, term, trunc, info = task.step(torch.rand(3, 8, generator=gen) * 2 - 1)
    assert not (term | trunc).any()
    after = task._qpos[:, 0:2]
    target = torch.tensor([50.0, 0.0], dtype=torch.float64)
    expected = ((target - before).norm(dim=1) - (target - after).norm(dim=1)) / task.dt
    torch.testing.assert_close(info["progress"], expected.float())
    assert task.dt == pytest.approx(4 / 240)
    parts = torch.stack(tuple(info["terms"].values())).sum(0)
    torch.testing.assert_close(reward, parts.float())

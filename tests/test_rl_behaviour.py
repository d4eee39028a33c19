"""The behaviour descriptor, measured by the runner on the real locomotion task and the fake one."""

from __future__ import annotations

import json
import math

import torch

from darlei import config as cfg
from darlei.config import TaskConfig
from darlei.contracts.behaviour import DESCRIPTOR_SIZE, descriptor_json, parse_descriptor
from darlei.rl.behaviour import CONTACT_FORCE_N, BehaviourMeter
from darlei.rl.runner import Runner
from darlei.rl.train import make_result
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from tests.fake_task import PointMassTask


def small(total: int, window: int) -> cfg.RunConfig:
    return cfg.override(cfg.preset("smoke"), ["ppo.horizon=8", "ppo.minibatch_size=64",
                                              f"train.total_steps={total}",
                                              f"train.fitness_window={window}"])


def test_quadruped_descriptor_from_a_short_training() -> None:
    c = small(total=512, window=256)
    task = LocomotionTask(quadruped_xml(), TaskConfig(num_envs=16, episode_length=20), seed=0)
    try:
        cols, scale = task.foot_force_columns()
        assert cols == slice(12 + 2 * task.act_dim, 12 + 2 * task.act_dim + task.num_feet)
        assert scale == task.cfg.contact_force_scale
        runner = Runner(task, c.ppo, c.train, seed=0)
        runner.train(c.train.total_steps)
        desc = runner.behaviour.descriptor()
        result = make_result(runner, task)
    finally:
        task.close()
    assert len(desc) == DESCRIPTOR_SIZE
    freqs = desc[:10]
    assert all(0.0 <= f <= 1.0 for f in freqs)
    assert list(freqs) == sorted(freqs, reverse=True)
    assert sum(f > 0 for f in freqs) >= 1  # a quadruped on the floor touches it
    assert freqs[task.num_feet:] == (0.0,) * (10 - task.num_feet)  # padding
    assert math.isfinite(desc[-1])  # 20-step episodes ended during training
    assert parse_descriptor(result.behaviour) == tuple(round(x, 6) for x in desc)


def test_contact_frequency_and_displacement_by_hand() -> None:
    """Two envs, two feet: foot forces chosen step by step; displacement = progress x dt."""

    class TwoFeet:
        num_envs, act_dim, dt = 2, 1, 0.5

        def foot_force_columns(self) -> tuple[slice, float]:
            return slice(12 + 2, 12 + 2 + 2), 0.1

    task = TwoFeet()
    meter = BehaviourMeter(task, window_steps=2, device=torch.device("cpu"))
    obs = torch.zeros(2, 12 + 2 + 4)
    col = 12 + 2
    big = (CONTACT_FORCE_N + 1) * 0.1
    steps = [([big, 0.0], [big, big]), ([0.0, 0.0], [big, 0.0]), ([big, big], [big, 0.0])]
    for k, (env0, env1) in enumerate(steps):
        obs[0, col:col + 2] = torch.tensor(env0)
        obs[1, col:col + 2] = torch.tensor(env1)
        done = torch.tensor([k == 2, False])
        meter.step(obs, torch.tensor([1.0, -2.0]), done)
    desc = meter.descriptor()
    # the window keeps the last 2 steps: foot 0 touched 3 of 4 env steps, foot 1 once
    assert desc[:3] == (0.75, 0.25, 0.0)
    assert desc[-1] == 1.5  # env 0's episode: 3 steps x 1 m/s x 0.5 s


def test_fake_task_has_no_feet_and_stores_displacement() -> None:
    c = small(total=256, window=128)
    task = PointMassTask(num_envs=8, episode_length=10)
    runner = Runner(task, c.ppo, c.train, seed=0)
    runner.train(c.train.total_steps)
    desc = runner.behaviour.descriptor()
    assert desc[:10] == (0.0,) * 10 and math.isfinite(desc[-1])
    text = make_result(runner, task).behaviour
    assert text is not None and len(json.loads(text)) == DESCRIPTOR_SIZE


def test_stored_form_round_trips_and_refuses_junk() -> None:
    d = tuple(float(i) / 10 for i in range(DESCRIPTOR_SIZE))
    assert parse_descriptor(descriptor_json(d)) == d
    assert descriptor_json((*d[:-1], math.nan)) is None
    for junk in (None, "", "[", "[1, 2]", '{"a": 1}', json.dumps(["x"] * DESCRIPTOR_SIZE)):
        assert parse_descriptor(junk) is None

"""Termination, time limit, subset resets, determinism and unstable worlds of the task."""

from __future__ import annotations

import pytest
import torch

from darlei.config import TaskConfig
from darlei.errors import ConfigError, SimulationError
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask

XML = quadruped_xml()


def make(n=4, **kw) -> LocomotionTask:
    return LocomotionTask(XML, TaskConfig(num_envs=n, **kw), seed=0)


def drop(task: LocomotionTask, env: int, z: float) -> None:
    """Put one env's torso at height z (joints as they are)."""
    q = task._qpos[[env]].clone()
    q[0, 2] = z
    task.physics.set_state(torch.tensor([env]), q, torch.zeros(1, task._nv, dtype=torch.float64))


def test_fall_terminates_with_death_cost_and_resets_only_that_env():
    task = make()
    task.reset()
    zero = torch.zeros(4, 8)
    task.step(zero)
    drop(task, 2, 0.11)  # below 0.5 x 0.33
    obs, reward, term, trunc, info = task.step(zero)
    assert term.tolist() == [False, False, True, False] and not trunc.any()
    assert reward[2].item() == -2.0 and (reward[[0, 1, 3]] > 0).all()
    assert info["final_obs"][2, 0].item() < task.termination_height
    assert obs[2, 0].item() == pytest.approx(0.33)         # new episode at the MJCF height
    assert obs[2, 1:7].abs().max().item() == 0.0           # root at rest
    assert torch.equal(obs[[0, 1, 3]], info["final_obs"][[0, 1, 3]])  # others untouched
    assert task._ep_len.tolist() == [2, 2, 0, 2]


def test_time_limit_truncates_the_transition_that_hits_it():
    task = make(3, episode_length=5)
    task.reset()
    zero = torch.zeros(3, 8)
    for step in range(1, 11):
        obs, _, term, trunc, info = task.step(zero)
        assert not term.any()
        assert trunc.all() == (step % 5 == 0) and trunc.any() == (step % 5 == 0)
        if trunc.any():
            torch.testing.assert_close(obs[:, 0], torch.full((3,), 0.33))
            assert not torch.equal(obs, info["final_obs"])


def test_training_start_spreads_the_episode_clocks_over_the_whole_episode():
    length, n = 40, 64
    task = make(n, episode_length=length)
    task.reset()
    assert task._ep_len.eq(0).all()  # a plain reset (evaluation, films) starts whole episodes
    task.begin_training()
    zero = torch.zeros(n, task.act_dim)
    first_end = torch.zeros(n, dtype=torch.int64)
    for step in range(1, length + 1):
        _, _, term, trunc, _ = task.step(zero)
        assert not term.any()  # the quadruped stands: every end here is the time limit
        first_end[trunc & (first_end == 0)] = step
    assert first_end.min() >= 1 and first_end.max() <= length  # every env ended once
    # the first episodes end at steps spread over the whole episode, not all at step 40
    ends = torch.bincount(first_end - 1, minlength=length).view(4, length // 4).sum(1)
    assert first_end.unique().numel() >= length // 2
    assert (ends >= n // 8).all(), ends.tolist()  # each quarter of the episode has >= 8 of 64
    # and afterwards they keep their phases: the next ends are exactly one episode later
    later = torch.zeros(n, dtype=torch.int64)
    for step in range(length + 1, 2 * length + 1):
        trunc = task.step(zero)[3]
        later[trunc & (later == 0)] = step
    torch.testing.assert_close(later, first_end + length)


def test_episode_clocks_stay_in_step_when_switched_off():
    task = make(8, episode_length=30, random_episode_start=False)
    task.reset()
    task.begin_training()
    assert task._ep_len.eq(0).all()


def test_reset_observation_comes_from_the_applied_state():
    task = make(2)
    obs = task.reset()
    # joint positions in the observation are the noisy reset pose, not zeros
    assert obs[:, 12:20].abs().max() > 0
    q = task.physics.qpos[:, task._act_qadr]
    scaled = (2 * q - (task._act_high + task._act_low)) / (task._act_high - task._act_low)
    torch.testing.assert_close(obs[:, 12:20], scaled.float())
    assert task._ep_len.eq(0).all()


def test_same_seed_same_episodes_other_seed_differs():
    def run(seed):
        task = LocomotionTask(XML, TaskConfig(num_envs=4, episode_length=6), seed=seed)
        out = [task.reset()]
        gen = torch.Generator().manual_seed(1)
        for _ in range(8):
            out.append(task.step(torch.rand(4, 8, generator=gen) * 2 - 1)[0])
        return torch.stack(out)

    a, b, c = run(0), run(0), run(1)
    assert torch.equal(a, b)
    assert not torch.equal(a[0], c[0])


def test_unstable_world_is_reset_and_counted():
    task = make()
    task.reset()
    task.physics.qvel[1, 2] = 1e4   # far above max_velocity
    obs, reward, term, trunc, info = task.step(torch.zeros(4, 8))
    assert info["unstable"].tolist() == [False, True, False, False]
    assert task.unstable_resets == 1
    assert trunc[1] and not term[1] and reward[1].item() == 0.0
    assert torch.isfinite(obs).all() and obs[1, 0].item() == pytest.approx(0.33)
    obs, *_ = task.step(torch.zeros(4, 8))
    assert task.unstable_resets == 1 and torch.isfinite(obs).all()


def test_persistent_instability_raises():
    task = make(max_velocity=1e-9)  # every world "blows up" every step
    task.reset()
    with pytest.raises(SimulationError, match="unstable"):
        for _ in range(20):
            task.step(torch.zeros(4, 8))
    assert task.unstable_resets >= 4 * 9


@pytest.mark.parametrize("bad", [float("nan"), float("inf")], ids=["nan", "inf"])
def test_non_finite_actions_are_named(bad):
    """NaN actions were reported as "simulation unstable" some steps later, NaN unnamed."""
    task = make()
    task.reset()
    actions = torch.zeros(4, 8)
    actions[2, 5] = bad
    word = "NaN" if bad != bad else "infinity"
    with pytest.raises(SimulationError, match=rf"actions hold {word} in 1 of 4 envs \(env 2 first\)"):
        task.step(actions)
    assert task.unstable_resets == 0


def test_quadruped_stands_at_rest():
    task = make(2)
    task.reset()
    zero = torch.zeros(2, 8)
    for _ in range(300):
        obs, _, term, _, _ = task.step(zero)
        assert not term.any()
    assert (obs[:, 0] > 0.2).all() and (obs[:, 10] > 0.95).all()


def test_bad_config_and_action_shape():
    with pytest.raises(ConfigError, match="num_envs"):
        make(0)
    with pytest.raises(ConfigError, match="substeps"):
        make(2, substeps=0)
    task = make()
    task.reset()
    with pytest.raises(ValueError, match="actions must be"):
        task.step(torch.zeros(4, 7))

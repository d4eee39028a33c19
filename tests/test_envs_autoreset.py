"""The VectorEnv's three autoreset modes, checked against each other and the real task, under
gymnasium's own vector wrappers; seeds given as lists; the old argument order."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import (
    ClipAction,
    DtypeObservation,
    FlattenObservation,
    NormalizeObservation,
    NormalizeReward,
    RecordEpisodeStatistics,
    RescaleAction,
    TransformObservation,
)

import darlei
from darlei import config as cfg
from darlei.envs import make_vec_env
from darlei.errors import ConfigError, EnvError
from darlei.tasks.body import QUADRUPED_PATH
from tests.bench_support import benchmark

SMOKE = cfg.preset("smoke")
SHORT = ("task.episode_length=5",)


def actions(env, steps: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, *env.action_space.shape)
                                               ).astype(np.float32)


def env_of(mode, num_envs: int = 3, overrides=SHORT, **kw):
    return make_vec_env(num_envs=num_envs, config=SMOKE, overrides=overrides,
                        autoreset_mode=mode, **kw)


def test_next_step_is_same_step_one_reset_step_late():
    """NEXT_STEP's ending step returns SAME_STEP's final_obs; its next step returns SAME_STEP's
    first observation of the new episode with reward 0 and no flag; from then on it is
    SAME_STEP's episode one step later, bit for bit (the same reset draws)."""
    same, nxt = env_of("same_step", seed=7), env_of(AutoresetMode.NEXT_STEP, seed=7)
    try:
        assert nxt.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
        acts = actions(same, 9)
        assert np.array_equal(same.reset(seed=7)[0], nxt.reset(seed=7)[0])
        for a in acts[:5]:
            s_obs, s_rew, s_term, s_trunc, s_info = same.step(a)
            n_obs, n_rew, n_term, n_trunc, n_info = nxt.step(a)
            assert np.array_equal(s_rew, n_rew)
            assert np.array_equal(s_term, n_term) and np.array_equal(s_trunc, n_trunc)
            assert "final_obs" not in n_info and n_info["_progress"].all()
        assert n_trunc.all()  # the time limit, all envs at step 5
        assert np.array_equal(np.stack(list(s_info["final_obs"])), n_obs)
        n_obs, n_rew, n_term, n_trunc, n_info = nxt.step(acts[5])  # the reset step
        assert np.array_equal(n_obs, s_obs)  # SAME_STEP's first observation
        assert not n_rew.any() and not (n_term | n_trunc).any()
        assert not n_info["_progress"].any() and not n_info["_unstable"].any()
        for k in range(5, 9):  # the new episodes, one step apart
            s_obs, s_rew, *_ = same.step(acts[k])
            n_obs, n_rew, *_ = nxt.step(acts[k])
            assert np.array_equal(s_obs, n_obs) and np.array_equal(s_rew, n_rew)
    finally:
        same.close()
        nxt.close()


def test_next_step_resets_only_the_env_that_ended():
    env = env_of("next_step")
    try:
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, np.float32)
        env.step(zero)
        env.task._ep_len[1] = 4  # env 1 hits the time limit at the next step
        obs, _, _, trunc, _ = env.step(zero)
        assert trunc.tolist() == [False, True, False]
        last = obs.copy()
        obs, rew, term, trunc, info = env.step(zero)
        assert rew[1] == 0 and rew[0] != 0 and not (term | trunc).any()
        assert info["_progress"].tolist() == [True, False, True]
        assert env.task._ep_len.tolist() == [3, 0, 3]
        assert not np.array_equal(obs[1], last[1])
    finally:
        env.close()


def test_next_step_counts_a_blown_up_env_once_and_shows_its_last_sound_obs():
    env = env_of("next_step", num_envs=2, overrides=())
    try:
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, np.float32)
        before, *_ = env.step(zero)
        before = before.copy()
        env.task.physics.qvel[1, 6] = float("nan")
        obs, rew, term, trunc, info = env.step(zero)
        assert trunc.tolist() == [False, True] and info["unstable"].tolist() == [False, True]
        assert np.array_equal(obs[1], before[1]) and rew[1] == 0
        obs, rew, term, trunc, info = env.step(zero)  # its reset step
        assert not info["unstable"].any() and not trunc.any() and np.isfinite(obs).all()
        assert env.task.unstable_resets == 1
    finally:
        env.close()


def test_disabled_leaves_ended_envs_until_a_masked_reset():
    env = env_of("disabled")
    try:
        assert env.metadata["autoreset_mode"] is AutoresetMode.DISABLED
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, np.float32)
        env.step(zero)
        env.task._ep_len[2] = 4
        obs, _, _, trunc, info = env.step(zero)
        assert trunc.tolist() == [False, False, True] and "final_obs" not in info
        with pytest.raises(EnvError, match=r"^env 2 ended and was not reset: with autoreset_mode "
                                           r"DISABLED, call reset\(options="):
            env.step(zero)
        for bad, what in ((trunc.tolist(), "NumPy bool array"),
                          (np.zeros(2, bool), r"shape \(3,\)"),
                          (np.zeros(3, bool), "resets no env")):
            with pytest.raises(EnvError, match=what):
                env.reset(options={"reset_mask": bad})
        with pytest.raises(EnvError, match="cannot go with a reset_mask"):
            env.reset(seed=1, options={"reset_mask": trunc})
        reset_obs, info = env.reset(options={"reset_mask": trunc})
        assert info == {} and np.array_equal(reset_obs[:2], obs[:2])  # the others untouched
        assert env.task._ep_len.tolist() == [2, 2, 0]
        env.step(zero)  # steps again
    finally:
        env.close()


def test_a_bad_autoreset_mode_is_a_one_line_error():
    with pytest.raises(ConfigError, match="autoreset_mode must be one of next_step, same_step, "
                                          "disabled"):
        env_of("sometimes")


OBSERVATION_WRAPPERS = {
    "TransformObservation": lambda env: TransformObservation(env, lambda o: o * 2.0),
    "FlattenObservation": FlattenObservation,
    "NormalizeObservation": NormalizeObservation,
    "DtypeObservation": lambda env: DtypeObservation(env, np.float64),
}
"""gymnasium's vector observation wrappers, in the order a learner would stack them."""

REFUSED = {"next_step": (), "disabled": ("NormalizeObservation",),
           "same_step": tuple(OBSERVATION_WRAPPERS)}
"""What gymnasium (1.4) refuses in each mode: every observation wrapper in SAME_STEP (the
issue's finding, and why NEXT_STEP is darlei's default), NormalizeObservation in DISABLED."""


def wrapped(mode):
    """The env under every gymnasium vector wrapper its mode takes."""
    env = env_of(mode, num_envs=2)
    width = env.single_observation_space.shape[0]
    env = RecordEpisodeStatistics(env)
    two = np.full(env.single_action_space.shape, 2.0, np.float32)
    env = RescaleAction(env, min_action=-two, max_action=two)
    env = ClipAction(env)
    for name, wrap in OBSERVATION_WRAPPERS.items():
        if name not in REFUSED[mode]:
            env = wrap(env)
    return NormalizeReward(env), width


@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_gymnasium_vector_wrappers_run_on_every_mode(mode):
    env, width = wrapped(mode)
    dtype = np.float32 if mode == "same_step" else np.float64
    try:
        obs, _ = env.reset(seed=0)
        assert obs.dtype == dtype and obs.shape == (2, width)
        acts = actions(env, 12)
        episodes = 0
        for a in acts * 2:
            obs, rew, term, trunc, info = env.step(a)
            assert obs.dtype == dtype and np.isfinite(obs).all() and np.isfinite(rew).all()
            done = term | trunc
            if done.any():
                episodes += int(info["_episode"].sum())
                assert (info["episode"]["l"][done] == 5).all()
                if mode == "disabled":
                    env.reset(options={"reset_mask": done})
        assert episodes == 2 * (12 // 5 if mode == "same_step" else 12 // 6)
    finally:
        env.close()


@pytest.mark.parametrize("mode", ["same_step", "disabled"])
def test_gymnasium_refuses_some_observation_wrappers_in_some_modes(mode):
    for name in REFUSED[mode]:
        env = env_of(mode, num_envs=1)
        with pytest.raises(ValueError, match="NEXT_STEP"):
            OBSERVATION_WRAPPERS[name](env)
        env.close()


def test_transform_observation_sees_the_same_observations_in_next_step():
    env = env_of("next_step", num_envs=2)
    plain = env_of("next_step", num_envs=2)
    space = Box(-np.inf, np.inf, env.single_observation_space.shape, np.float32)
    shifted = TransformObservation(env, lambda o: o + 1.0, single_observation_space=space)
    try:
        a, _ = shifted.reset(seed=3)
        b, _ = plain.reset(seed=3)
        assert np.allclose(a, b + 1.0)
        for act in actions(env, 7):
            assert np.allclose(shifted.step(act)[0], plain.step(act)[0] + 1.0)
    finally:
        shifted.close()
        plain.close()


def test_a_list_of_seeds_seeds_the_envs_together():
    env = make_vec_env(num_envs=3, config=SMOKE)
    try:
        first = env.reset(seed=4)[0].copy()
        assert np.array_equal(env.reset(seed=[4, 5, 6])[0], first)  # gymnasium's meaning of 4
        listed = env.reset(seed=[9, 1, 3])[0].copy()
        assert np.array_equal(env.reset(seed=np.array([9, 1, 3]))[0], listed)
        assert not np.array_equal(env.reset(seed=[9, 1, 2])[0], listed)
        assert not np.array_equal(listed, first)
        env.reset(seed=[None, None, None])  # no seed: the stream goes on
        for bad, what in (([1, 2], "one per env"), ([1, None, 2], "non-negative ints"),
                          ([1.5, 2, 3], "non-negative ints"), ([-1, 0, 1], "non-negative"),
                          (-3, "non-negative int"), ("7", "an int, a list of 3 ints")):
            with pytest.raises(EnvError, match=what):
                env.reset(seed=bad)
    finally:
        env.close()


def test_the_old_argument_order_and_name_still_work_with_a_warning():
    with pytest.warns(DeprecationWarning, match=r"the body comes first, as the env id in "
                                                r"gymnasium.make_vec") as seen:
        old = make_vec_env(2, QUADRUPED_PATH, config=SMOKE)
    assert seen[0].filename == __file__  # points at the caller
    with pytest.warns(DeprecationWarning, match="the argument is named body"):
        named = darlei.make_vec_env(source=QUADRUPED_PATH, num_envs=2, config=SMOKE)
    with pytest.warns(DeprecationWarning, match="the body comes first") as seen:
        counted = darlei.make_vec_env(2, config=SMOKE)
    assert seen[0].filename == __file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = darlei.make_vec_env(QUADRUPED_PATH, 2, config=SMOKE)
    try:
        assert old.num_envs == named.num_envs == counted.num_envs == new.num_envs == 2
        firsts = [e.reset(seed=1)[0] for e in (old, named, counted, new)]
        assert all(np.array_equal(firsts[0], f) for f in firsts[1:])
        with pytest.raises(TypeError, match="both body and source"):
            darlei.make_vec_env(QUADRUPED_PATH, source=QUADRUPED_PATH)
    finally:
        for e in (old, named, counted, new):
            e.close()


def test_the_task_refuses_a_restart_mask_while_it_autoresets():
    env = make_vec_env(num_envs=2, config=SMOKE)
    try:
        with pytest.raises(ValueError, match="restart needs autoreset=False"):
            env.task.step(torch.zeros(2, env.task.act_dim), restart=torch.zeros(2, dtype=bool))
    finally:
        env.close()


def test_the_autoreset_benchmark_writes_both_rates_and_the_cost(tmp_path):
    module = benchmark("bench_autoreset")
    out = tmp_path / "b.json"
    assert module.main(["--envs", "2", "--steps", "6", "--repeats", "2", "--warmup", "1",
                        "--episode-length", "3", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert len(result["env_steps_per_s"]["next_step"]) == 2 and result["episode_length"] == 3
    assert result["episodes_ended"]["same_step"] == [4, 4]  # 6 steps of 3, two envs
    assert result["episodes_ended"]["next_step"][0] >= 2
    assert result["next_step_cost"] == pytest.approx(1 - result["ratio_median"])
    assert result["machine"]["cpu"] and result["machine"]["cores"] >= 1

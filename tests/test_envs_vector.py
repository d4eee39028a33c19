"""darlei's task as a gymnasium 1.x VectorEnv: spaces, seeding, SAME_STEP autoreset, info,
render, registration, zero copy, and the benchmark (the other modes: test_envs_autoreset.py;
the single env and gymnasium's checker: test_envs_single.py)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from darlei import config as cfg
from darlei.envs import ENV_ID, make_vec_env
from darlei.envs.build import build_task
from darlei.errors import ConfigError, EnvError, ModelError
from darlei.morphology.mjcf import to_xml
from darlei.morphology.sample import initial_pool
from darlei.tasks.body import QUADRUPED_PATH, quadruped_xml
from darlei.worlds.registry import world_obs_size
from tests.bench_support import benchmark
from tests.render_support import needs_gl

SMOKE = cfg.preset("smoke")
SHORT = ("task.episode_length=5",)


def actions(env, steps: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, *env.action_space.shape)
                                               ).astype(np.float32)


def test_spaces_dtypes_and_shapes():
    env = make_vec_env(num_envs=3, config=SMOKE)
    try:
        assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # gymnasium's default
        single = env.single_observation_space
        assert single.shape == (env.task.obs_dim,) and single.dtype == np.float32
        assert env.single_action_space.shape == (env.task.act_dim,)
        assert (env.single_action_space.low == -1).all() and (env.single_action_space.high == 1).all()
        assert env.observation_space == batch_space(single, 3)
        assert env.action_space == batch_space(env.single_action_space, 3)
        obs, info = env.reset(seed=0)
        assert info == {} and obs.dtype == np.float32 and obs in env.observation_space
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert obs.shape == (3, env.task.obs_dim) and obs in env.observation_space
        assert rew.shape == (3,) and rew.dtype == np.float32
        assert term.dtype == trunc.dtype == np.bool_ and term.shape == trunc.shape == (3,)
        assert info["progress"].shape == (3,) and info["progress"].dtype == np.float32
        assert info["_progress"].all() and not info["unstable"].any() and "final_obs" not in info
    finally:
        env.close()


@pytest.mark.filterwarnings("ignore::darlei.tasks.body.RetimedWarning")  # the genome's MJCF
def test_every_kind_of_body_gives_the_same_creature(tmp_path):
    genome = initial_pool(SMOKE.morphology, 1, seed=11)[0]
    xml = to_xml(genome, SMOKE.morphology)
    (tmp_path / "g.json").write_text(genome.to_json())
    (tmp_path / "c.xml").write_text(xml)
    firsts = []
    for body in (genome, genome.to_json(), tmp_path / "g.json", xml, str(tmp_path / "c.xml")):
        env = make_vec_env(body, 2, config=SMOKE)
        firsts.append(env.reset(seed=5)[0].copy())
        env.close()
    assert all(np.array_equal(firsts[0], f) for f in firsts[1:])
    quad = make_vec_env(QUADRUPED_PATH, 2, config=SMOKE)
    assert quad.xml == quadruped_xml() and quad.single_action_space.shape == (8,)
    quad.close()


def test_a_world_adds_its_observation():
    over = ["task.terrain_instances=2"]
    env = make_vec_env(num_envs=2, world="variable", config=SMOKE, overrides=over)
    try:
        extra = world_obs_size(cfg.override(SMOKE, [*over, "task.world=variable"]).task)
        assert env.config.task.world == "variable" and extra > 0  # its height map
        assert env.single_observation_space.shape == (44 + extra,)
        env.reset(seed=0)
        obs, *_ = env.step(env.action_space.sample())
        assert obs.shape == (2, 44 + extra) and np.isfinite(obs).all()
    finally:
        env.close()


def test_bad_world_and_body_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="task.world"):
        make_vec_env(num_envs=2, world="moon", config=SMOKE)
    with pytest.raises(ModelError, match="does not exist"):
        make_vec_env(tmp_path / "none.xml", 2, config=SMOKE)
    with pytest.raises(ConfigError, match="render_mode"):
        make_vec_env(num_envs=2, config=SMOKE, render_mode="human")


def rollout(env, acts, seed):
    out = [env.reset(seed=seed)[0].copy()]
    for a in acts:
        obs, rew, *_ = env.step(a)
        out += [obs.copy(), rew[:, None].copy()]
    return np.concatenate(out, 1)


def test_reset_seed_is_deterministic_and_seeds_differ():
    env = make_vec_env(num_envs=3, config=SMOKE)
    other = make_vec_env(num_envs=3, config=SMOKE, seed=9)
    try:
        acts = actions(env, 8)
        a = rollout(env, acts, seed=3)
        assert np.array_equal(a, rollout(env, acts, seed=3))      # same env, after stepping
        assert np.array_equal(a, rollout(other, acts, seed=3))    # another env built with 9
        assert not np.array_equal(a, rollout(env, acts, seed=4))
        first = env.reset()[0].copy()  # no seed: the next draws of the same stream
        assert not np.array_equal(first, env.reset()[0])
    finally:
        env.close()
        other.close()


def test_same_step_autoreset_follows_the_task_exactly():
    """At the step that ends an episode the obs is the new episode's first, final_obs the
    last one of the old; the next step is an ordinary one (not a reset step as in NEXT_STEP)."""
    env = make_vec_env(num_envs=3, config=SMOKE, overrides=SHORT, autoreset_mode="same_step")
    config = cfg.override(SMOKE, [*SHORT, "task.num_envs=3"])
    task = build_task(env.xml, config, seed=7)
    try:
        acts = actions(env, 7)
        obs, _ = env.reset(seed=7)
        assert np.array_equal(obs, task.reset().numpy())
        for k, a in enumerate(acts, start=1):
            obs, rew, term, trunc, info = env.step(a)
            t_obs, t_rew, t_term, t_trunc, t_info = task.step(torch.from_numpy(a))
            assert np.array_equal(obs, t_obs.numpy()) and np.array_equal(rew, t_rew.numpy())
            assert np.array_equal(term, t_term.numpy()) and np.array_equal(trunc, t_trunc.numpy())
            if k != 5:
                assert not (term | trunc).any() and "final_obs" not in info
                continue
            assert trunc.all() and not term.any()  # the time limit, all envs together
            assert info["_final_obs"].all() and info["final_obs"].dtype == object
            final = np.stack(list(info["final_obs"]))
            assert np.array_equal(final, t_info["final_obs"].numpy())
            assert not np.array_equal(final, obs)
            assert info["_final_info"].all() and info["final_info"]["_progress"].all()
            assert np.array_equal(info["final_info"]["progress"], t_info["progress"].numpy())
            assert not info["_progress"].any() and not info["progress"].any()
            started = obs.copy()
        fresh = build_task(env.xml, config, seed=7)
        assert started[:, 0] == pytest.approx(fresh.reset().numpy()[:, 0])  # start height
        fresh.close()
    finally:
        env.close()
        task.close()


def test_one_env_ends_and_only_it_is_marked():
    env = make_vec_env(num_envs=3, config=SMOKE, overrides=SHORT, autoreset_mode="same_step")
    try:
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, np.float32))
        env.task._ep_len[1] = 4  # env 1 hits the time limit at the next step
        obs, rew, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert trunc.tolist() == [False, True, False]
        assert info["_final_obs"].tolist() == [False, True, False]
        assert info["final_obs"][0] is None and info["final_obs"][1].shape == obs[1].shape
        assert info["_progress"].tolist() == [True, False, True]
        assert info["final_info"]["_progress"].tolist() == [False, True, False]
    finally:
        env.close()


def test_gymnasium_statistics_wrapper_counts_episodes_in_same_step_mode():
    env = RecordEpisodeStatistics(make_vec_env(num_envs=2, config=SMOKE, overrides=SHORT,
                                               autoreset_mode=AutoresetMode.SAME_STEP))
    env.reset(seed=0)
    for a in actions(env, 5):
        *_, info = env.step(a)
    assert info["_episode"].all() and (info["episode"]["l"] == 5).all()
    env.close()


def test_close_is_idempotent_and_a_closed_env_says_so_in_one_line():
    env = make_vec_env(num_envs=2, config=SMOKE)
    env.reset(seed=0)
    env.close()
    env.close()
    assert env.closed
    for use in (lambda: env.step(env.action_space.sample()), env.reset, env.render):
        with pytest.raises(EnvError, match=r"^this env is closed \(close\(\) was called\)"):
            use()


@needs_gl
def test_render_returns_one_frame_per_env():
    env = make_vec_env(num_envs=2, config=SMOKE, render_mode="rgb_array", width=96, height=64)
    plain = make_vec_env(num_envs=2, config=SMOKE)
    try:
        env.reset(seed=0)
        before = env.render()
        for a in actions(env, 10):
            env.step(a)
        after = env.render()
        assert len(after) == 2 and all(f.shape == (64, 96, 3) and f.dtype == np.uint8
                                       for f in after)
        assert not np.array_equal(before[0], after[0]) and after[0].std() > 5
        assert plain.render() is None
    finally:
        env.close()
        plain.close()


@needs_gl
def test_render_shows_the_creature_in_a_terrain_world():
    """A terrain's extent scales MuJoCo's clipping planes (the default preset's variable world,
    ~800 m wide, put the near one 8 m out, beyond the creature): the frames hold them at
    2 cm and 200 m whatever the world's size."""
    env = make_vec_env(num_envs=1, world="variable", config=SMOKE,
                       overrides=["task.terrain_instances=2"], render_mode="rgb_array",
                       width=96, height=64)
    try:
        env.reset(seed=0)
        frame = env.render()[0].astype(int)
        model = env._frames.model
        assert model.stat.extent > 50
        assert model.vis.map.znear * model.stat.extent <= 0.02 + 1e-9
        assert model.vis.map.zfar * model.stat.extent <= 200 + 1e-6
        assert (frame[..., 0] - frame[..., 2] > 100).mean() > 0.02  # the orange quadruped
    finally:
        env.close()


def test_gymnasium_make_vec_builds_it_by_id():
    xml = quadruped_xml()
    env = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", body=xml,
                       world="flat", config=SMOKE, seed=1)
    try:
        assert env.num_envs == 3 and env.spec.id == ENV_ID
        assert env.reset(seed=1)[0].shape == (3, 44)
    finally:
        env.close()
    env = gym.make_vec(f"darlei.envs:{ENV_ID}", num_envs=2, config=SMOKE)  # default mode
    assert env.num_envs == 2
    env.close()


class Recording:
    """The real task, keeping the tensors its last step returned."""

    def __init__(self, task) -> None:
        self.task, self.last = task, None

    def __getattr__(self, name):
        return getattr(self.task, name)

    def step(self, actions, **modes):
        self.last = self.task.step(actions, **modes)
        return self.last


def test_arrays_are_views_of_the_tasks_tensors():
    env = make_vec_env(num_envs=2, config=SMOKE)
    try:
        env.reset(seed=0)
        env.task = Recording(env.task)
        obs, rew, term, trunc, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        t_obs, t_rew, t_term, t_trunc, _ = env.task.last
        for a, t in ((obs, t_obs), (rew, t_rew), (term, t_term), (trunc, t_trunc)):
            assert np.shares_memory(a, t.numpy())
        env.task = env.task.task
    finally:
        env.close()


def test_benchmark_writes_both_rates(tmp_path):
    module = benchmark("bench_vecenv")
    out = tmp_path / "b.json"
    assert module.main(["--envs", "2", "--steps", "3", "--repeats", "2", "--warmup", "1",
                        "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert len(result["task_env_steps_per_s"]) == len(result["vecenv_env_steps_per_s"]) == 2
    assert result["ratio_median"] > 0 and result["added_us_per_step_median"] > 0


def test_a_step_before_reset_is_an_error():
    """It returned a reward of -59998.9 in every env, and nothing said why."""
    from gymnasium.error import ResetNeeded

    from darlei.errors import DarleiError

    env = make_vec_env(num_envs=2, config=SMOKE, overrides=SHORT)
    with pytest.raises(ResetNeeded, match="reset") as e:
        env.step(actions(env, 1)[0])
    assert isinstance(e.value, DarleiError)
    env.reset(seed=0)
    env.step(actions(env, 1)[0])  # after reset(), as gymnasium's envs have it
    env.close()

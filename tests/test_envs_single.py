"""One darlei env through gymnasium: `gymnasium.make`, its checker, `make_vec(..., "sync")`, and
the registration on import."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import SyncVectorEnv

from darlei import config as cfg
from darlei.envs import ENV_ID, LocomotionEnv
from darlei.envs.build import build_task
from darlei.errors import EnvError
from darlei.tasks.body import QUADRUPED_PATH, quadruped_xml

SMOKE = cfg.preset("smoke")
SHORT = ("task.episode_length=5",)


@pytest.mark.filterwarnings("ignore:.*Box observation space m")  # unbounded, by design
def test_gymnasium_make_gives_one_env_that_passes_the_checker():
    env = gym.make(ENV_ID, body=QUADRUPED_PATH, world="flat", config=SMOKE)
    try:
        assert isinstance(env.unwrapped, LocomotionEnv) and env.spec.id == ENV_ID
        assert env.observation_space.shape == (44,) and env.action_space.shape == (8,)
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_the_single_env_steps_the_task_darlei_trains_on():
    env = LocomotionEnv(quadruped_xml(), config=SMOKE, overrides=SHORT, seed=3)
    config = cfg.override(SMOKE, [*SHORT, "task.num_envs=1", "task.nthread=1"])
    task = build_task(quadruped_xml(), config, seed=3)
    try:
        assert env.task.cfg.nthread == 1 and env.task.num_envs == 1
        obs, info = env.reset(seed=3)
        assert info == {} and np.array_equal(obs, task.reset().numpy()[0])
        acts = np.random.default_rng(0).uniform(-1, 1, (5, 8)).astype(np.float32)
        for k, a in enumerate(acts, start=1):
            obs, rew, term, trunc, info = env.step(a)
            t_obs, t_rew, t_term, t_trunc, t_info = task.step(torch.from_numpy(a[None]))
            assert isinstance(rew, float) and rew == float(t_rew[0])
            assert (term, trunc) == (bool(t_term[0]), bool(t_trunc[0]))
            assert set(info) == {"progress", "unstable"}
            assert trunc == (k == 5) and not term  # the time limit, at step 5
        assert np.array_equal(obs, t_info["final_obs"].numpy()[0])  # the episode's last
        with pytest.raises(EnvError, match=r"^the episode ended \(terminated or truncated\): "
                                           r"call reset\(\) before stepping again$"):
            env.step(acts[0])
        assert env.reset()[0].shape == (44,)
        env.step(acts[0])
    finally:
        env.close()
        task.close()


def test_make_vec_sync_runs_single_envs_through_an_episode_end():
    env = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", config=SMOKE,
                       overrides=list(SHORT))
    try:
        assert isinstance(env, SyncVectorEnv)
        first, _ = env.reset(seed=0)
        assert first.shape == (2, 44) and not np.array_equal(first[0], first[1])  # seeds 0, 1
        for _ in range(5):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert trunc.all()
        obs, rew, *_ = env.step(env.action_space.sample())  # gymnasium's NEXT_STEP reset
        assert not rew.any() and obs.shape == (2, 44)
    finally:
        env.close()


def test_import_darlei_registers_the_id_when_gymnasium_is_loaded():
    code = ("import gymnasium as gym, darlei, sys; spec = gym.spec('darlei/Locomotion-v0'); "
            "print(spec.entry_point, spec.vector_entry_point, 'darlei.envs.vector' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["darlei.envs.single:LocomotionEnv", "darlei.envs.vector:make_vec_env",
                   "False"]  # registered without loading torch or MuJoCo
    code = "import darlei, sys; print('gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["False"]  # and never imports gymnasium itself

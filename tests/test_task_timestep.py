"""A body brought from another MJCF (gymnasium's ant.xml): the task re-times it and says so in
one line, or keeps the file's timestep with `task.timestep=model`; darlei's own bodies are
re-timed silently, exactly as before."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium
import mujoco
import numpy as np
import pytest

import darlei
from darlei import config as cfg
from darlei.envs import make_vec_env
from darlei.errors import ConfigError
from darlei.morphology.sample import initial_pool
from darlei.tasks.body import RetimedWarning, load_body, quadruped_xml, retiming

SMOKE = cfg.preset("smoke")
ANT = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "ant.xml"
RK4 = int(mujoco.mjtIntegrator.mjINT_RK4)
NOTE = (r"^ant: the task steps it at task.timestep 0.00416667 s, not the file's 0.01 s \(its "
        r"RK4 integrator is kept\), 4 substeps per action \(0.01667 s\); set "
        r"task.timestep=model to keep the file's$")


def test_another_mjcf_is_re_timed_with_one_line_saying_so():
    assert 'timestep="0.01"' in ANT.read_text() and 'integrator="RK4"' in ANT.read_text()
    with pytest.warns(RetimedWarning, match=NOTE) as seen:
        env = make_vec_env(ANT, 2, config=SMOKE)
    try:
        assert len(seen) == 1 and seen[0].filename == __file__  # points at the caller
        model = env.task.arena.model
        assert model.opt.timestep == SMOKE.task.timestep and model.opt.integrator == RK4
        assert env.task.dt == 4 * SMOKE.task.timestep
        assert env.single_observation_space.shape == (44,)  # darlei's layout, 8 motors 4 feet
    finally:
        env.close()


def test_task_timestep_model_keeps_the_files_timestep_and_integrator():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RetimedWarning)
        env = make_vec_env(ANT, 2, config=SMOKE, overrides=["task.timestep=model"])
    try:
        model = env.task.arena.model
        assert model.opt.timestep == 0.01 and model.opt.integrator == RK4
        assert env.task.dt == pytest.approx(0.04) and env.metadata["render_fps"] == 25
        env.reset(seed=0)
        for _ in range(20):
            obs, rew, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
    finally:
        env.close()


def test_darlei_bodies_are_re_timed_silently_as_before():
    genome = initial_pool(SMOKE.morphology, 1, seed=3)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RetimedWarning)
        for body in (None, genome, genome.to_json()):
            env = make_vec_env(body, 1, config=SMOKE)
            assert env.task.arena.model.opt.timestep == 1 / 240
            assert env.task.dt == SMOKE.task.substeps * SMOKE.task.timestep  # bit for bit
            env.close()
    assert load_body(quadruped_xml(), 1 / 240).spec.compile().opt.timestep == 1 / 240


def test_the_note_is_none_when_nothing_changes():
    text = ANT.read_text()
    assert retiming(text, cfg.override(SMOKE, ["task.timestep=0.01"]).task) is None
    assert retiming(text, cfg.override(SMOKE, ["task.timestep=model"]).task) is None
    assert retiming(quadruped_xml(), SMOKE.task) is None  # it is written at 1/240 s
    assert retiming("<mujoco", SMOKE.task) is None  # the task's own error says why


def test_train_says_it_too(tmp_path):
    small = ["train.total_steps=64", "train.fitness_window=32", "task.num_envs=4",
             "ppo.horizon=16", "ppo.minibatch_size=64"]
    with pytest.warns(RetimedWarning, match=NOTE):
        result = darlei.train(ANT, darlei.make_config("smoke", overrides=small), seed=0)
    assert result.env_steps >= 64


@pytest.mark.parametrize("value", ["fast", "", "models"])
def test_a_bad_timestep_is_one_line(value):
    with pytest.raises(ConfigError, match=r"^task.timestep must be a number of seconds or "
                                          r"'model', got"):
        cfg.override(SMOKE, [f"task.timestep={value}"])


def test_darlei_train_prints_the_note_as_one_line(capsys, tmp_path):
    from darlei.cli import main

    code = main(["train", str(ANT), "--preset", "smoke", "--steps", "64", "--num-envs", "4",
                 "--set", "ppo.horizon=16", "--set", "ppo.minibatch_size=64",
                 "--set", "train.fitness_window=32", "--out", str(tmp_path / "out"), "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 0
    assert err == [f"darlei: note: {NOTE[1:-1]}".replace("\\", "")]

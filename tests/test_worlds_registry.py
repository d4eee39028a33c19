"""The world registry: every `task.world` name builds, with the documented observation layout."""

from __future__ import annotations

import pytest
import torch

from darlei.errors import ConfigError
from darlei.registry import WORLDS as REGISTERED
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from darlei.worlds import registry
from darlei.worlds.registry import evaluation_tasks, evolution_worlds, world_obs_size
from tests.worlds_support import task_cfg

XML = quadruped_xml()
WORLDS = REGISTERED.names()
VARIABLE = ("variable", "manipulation", "obstacle", "escape_bowl")
"""The worlds whose knobs are the variable terrain's (darlei/worlds/options.py)."""
PAPER = 44
"""The quadruped's 12 + 3A + 2F columns."""
EXTRA = {"flat": 0, "variable": 209, "manipulation": 209 + 12, "patrol": 3, "point_nav": 3,
         "obstacle": 209, "incline": 0, "push_box_incline": 12, "exploration": 0,
         "escape_bowl": 209, "manipulate_ball": 12}
"""Entries each world adds after the paper's (docs/worlds.md), default config."""


def test_registry_names_every_world_of_the_config_and_the_evaluation_tasks():
    assert WORLDS == ("flat", "variable", "manipulation", "patrol", "point_nav", "obstacle",
                      "incline", "push_box_incline", "exploration", "escape_bowl",
                      "manipulate_ball")
    assert evolution_worlds() == ("flat", "variable", "manipulation")
    assert evaluation_tasks() == ("patrol", "point_nav", "obstacle", "incline",
                                  "push_box_incline", "exploration", "escape_bowl",
                                  "manipulate_ball")
    assert all(registry.entry(n).info["kind"] == registry.EVALUATION
               for n in evaluation_tasks())
    with pytest.raises(ConfigError, match="task.world must be one of"):
        registry.entry("lava")
    with pytest.raises(ConfigError, match="task.world must be one of flat, variable"):
        task_cfg(world="lava")
    with pytest.raises(ConfigError, match="task.collisions"):
        task_cfg(world="patrol", collisions=True)


@pytest.mark.parametrize("name", WORLDS)
def test_each_world_builds_with_its_observation_size(name):
    cfg = task_cfg(num_envs=3, world=name, terrain_instances=2)
    assert world_obs_size(cfg) == EXTRA[name]
    task = LocomotionTask(XML, cfg, seed=0)
    try:
        assert task.obs_dim == PAPER + EXTRA[name]
        obs = task.reset()
        assert obs.shape == (3, task.obs_dim) and torch.isfinite(obs).all()
        obs, reward, term, trunc, info = task.step(torch.zeros(3, task.act_dim))
        assert torch.isfinite(obs).all() and torch.isfinite(reward).all()
        assert not (term | trunc).any() and task.unstable_resets == 0
        world = task.world
        assert task.physics.qpos.shape[1] == task._nq + world.object_nq
        assert task.physics.sensordata.shape[1] == task._sens.shape[1] + world.extra_sensors
    finally:
        task.close()


def test_height_map_resolution_zero_drops_the_map_of_every_world_that_has_one():
    for name in ("variable", "manipulation", "obstacle", "escape_bowl"):
        cfg = task_cfg(world=name, height_map_resolution=0.0)
        assert world_obs_size(cfg) == EXTRA[name] - 209


@pytest.mark.parametrize("name", [n for n in WORLDS if n != "flat"])
def test_same_seed_same_episodes_in_every_world(name):
    def run(seed: int) -> torch.Tensor:
        task = LocomotionTask(XML, task_cfg(num_envs=4, world=name, terrain_instances=1,
                                              episode_length=12), seed=seed)
        out = [task.reset()]
        gen = torch.Generator().manual_seed(0)
        for _ in range(16):  # past the time limit: resets draw again
            out.append(task.step(torch.rand(4, task.act_dim, generator=gen) * 2 - 1)[0])
        task.close()
        return torch.stack(out)

    a, b, c = run(5), run(5), run(6)
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["manipulation", "point_nav"])
def test_short_training_runs_end_to_end(name):
    import numpy as np

    from darlei import config as cfg
    from darlei.contracts.job import make_job
    from darlei.rl.train import train

    config = cfg.override(cfg.preset("smoke"), [
        f"task.world={name}", "task.num_envs=32", "task.episode_length=200",
        *([f"task.{name}.terrain_instances=4"] if name in VARIABLE else []),
        "train.total_steps=8192", "train.fitness_window=2048",
        "train.device=cpu"])
    result = train(make_job(config, 0, XML))
    assert result.env_steps >= 8192
    assert np.isfinite(result.fitness) and result.unstable_resets == 0

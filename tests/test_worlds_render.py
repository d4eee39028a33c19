"""Worlds appear in films: the terrain and the box are drawn from the task's own world spec."""

from __future__ import annotations

import dataclasses

import imageio.v3 as iio
import numpy as np
import torch

from darlei import config as cfg
from darlei.render import films
from darlei.render.pictures import FILM, compile_picture
from darlei.rl.checkpoint import save_checkpoint
from darlei.rl.networks import ActorCritic
from darlei.tasks.body import quadruped_xml
from darlei.tasks.locomotion import LocomotionTask
from tests.render_support import needs_gl
from tests.worlds_support import task_cfg

XML = quadruped_xml()
W, H = 160, 120


def task_of(world: str, **kw) -> LocomotionTask:
    return LocomotionTask(XML, task_cfg(num_envs=1, world=world, terrain_instances=2,
                                              nthread=1, **kw), seed=0)


def frames(task: LocomotionTask, qpos: list[np.ndarray], terrain: bool = True) -> list:
    model, _ = compile_picture(task.arena.spec, W, H, FILM, floor_reach=10.0)
    if terrain:
        task.world.after_compile(model)
    it = iter(qpos)
    return films.film(model, lambda: next(it, None), width=W, height=H)


@needs_gl
def test_a_frame_of_variable_terrain_shows_the_terrain():
    task = task_of("variable", terrain_types=("hills",))
    task.reset()
    world = task.world
    cor = world.corridors[int(world.tiles[0])]
    hill = next(s for s in cor.segments if s.kind == "hills")
    q = task.physics.qpos[0].numpy().copy()
    q[0] += hill.start - task.cfg.world_options.terrain_start_flat - 1.0  # at the foot of a hill, facing it
    with_hills = frames(task, [q])[0]
    without = frames(task, [q], terrain=False)[0]  # the hfield left at its lowest: flat
    changed = np.abs(with_hills.astype(int) - without.astype(int)).max(-1) > 30
    assert changed.mean() > 0.02
    task.close()


@needs_gl
def test_a_frame_of_the_manipulation_world_shows_the_box():
    task = task_of("manipulation", terrain_types=())
    task.reset()
    q = task.physics.qpos[0].numpy().copy()
    nq = task._nq
    q[nq:nq + 3] = q[0:3] + np.array([0.8, 0.0, -0.1])  # the box just ahead of the creature
    gone = q.copy()
    gone[nq + 2] = -50.0
    shown, hidden = frames(task, [q, gone])
    changed = np.abs(shown.astype(int) - hidden.astype(int)).max(-1) > 30
    assert changed.mean() > 0.01
    # the box is blue (the creature orange): blue well above red where it is drawn
    rgb = shown[changed].astype(int)
    assert (rgb[:, 2] - rgb[:, 0] > 40).mean() > 0.5
    task.close()


@needs_gl
def test_film_of_a_checkpoint_in_the_manipulation_world(tmp_path):
    config = cfg.override(cfg.preset("smoke"), ["task.world=manipulation",
                                                "task.manipulation.terrain_instances=2"])
    task = LocomotionTask(XML, dataclasses.replace(config.task, num_envs=1), seed=0)
    net = ActorCritic(task.obs_dim, task.act_dim, config.ppo)
    task.close()
    path = save_checkpoint(tmp_path / "checkpoint.pt", net, config, XML, env_steps=0, seed=0)
    out = films.film_checkpoint(path, tmp_path / "push.mp4", seconds=0.5, fps=10, width=W,
                                height=H)
    video = iio.imread(out, index=None)
    assert video.shape == (5, H, W, 3) and video[0].std() > 10.0


def test_the_picture_model_of_a_world_has_the_tasks_coordinates():
    task = task_of("manipulation")
    model, _ = compile_picture(task.arena.spec, W, H, FILM)
    assert model.nq == task.physics.qpos.shape[1] and model.nhfield == 1
    torch.testing.assert_close(torch.as_tensor(model.hfield_size),
                               torch.as_tensor(task.arena.model.hfield_size))
    task.close()
    flat = task_of("flat")
    assert flat.arena.spec is None  # the flat world's film draws the MJCF itself
    flat.close()
